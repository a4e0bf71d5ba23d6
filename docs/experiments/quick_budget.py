"""How the quick profile fits its 15-minute budget on the 2-core AMD EPYC (twelfth session).

    python3 docs/experiments/quick_budget.py REF_RUN A_RUN A_LOG B_RUN B_LOG

Each RUN is a `make study` run folder (its `metrics.json`), each LOG the output of `/usr/bin/time -v make study
...` on a fresh data folder with nothing else running (its "Elapsed (wall clock)" line). REF_RUN is the quick
profile as it was (fp32, 400 steps; `runs/quick12`, 18 min 19 s at 87bae20).

Why: `make study` (quick) took 20 min 11 s (quick11) and 18 min 19 s (quick12) on this CPU, against the issue's
15 minutes. The commit before this one (dec29d7) saves time with the same weights; it cannot save enough. So
training must give, and the question this script answers is which way costs the least validation accuracy.
The eleventh session's rule asked another question (is bf16 as accurate as fp32?) and its answer stays no.

The candidates, each the quick profile with these values changed:
- A: `bf16: "auto"` (bf16 autocast on this CPU, `avx512_bf16`); every length as before. Its models are those of
  `runs/quick11_bf16` (a run on this CPU is bit-reproducible: quick12 gave quick11's validation ARIs to the last
  digit), whose validation ARI was read last session: A 0.701, B 0.845, C 0.537, mean 0.695.
- B: fp32 with shorter training, chosen to take about A's time: `steps: 250` (was 400), `cross_steps: 20` with
  `cross_batch_size: 32` (was 60 steps of 16 queries), `real_steps: 120` (was 200).

Rule, declared before B was trained and before either was timed: a candidate is eligible if its study took at
most 14 min 0 s (a minute's margin: this VM's speed swings by 10-25 % between runs). Of the eligible ones, the one
with the higher mean over subsets A, B, C of the mean validation ARI of the 3 seeds is adopted; within 0.005 of
each other, B (no precision change). If neither is eligible, neither is adopted and the profile stays as it is.

Added after the verdict (B) was read, so not part of the declared rule: the cross-scene variants' validation
score, notebook 07's mean anchor R on the other subsets' validation drives at K = 6 (`sweep`, validation drives
only). The rule looked at the main model alone, but B also cut the cross-scene training, which the main model's
score cannot see. Its output showed that at 20 steps the trained variants score at the random-init encoder's level
(B: 0.529-0.637, random init 0.532), while A keeps the fp32 profile's level; so B was not adopted (README, quick
profile; docs/experiments/README.md, twelfth session).
"""
from __future__ import annotations

import json
import re
import sys


def val_ari(run: str) -> dict[str, list[float]]:
    m = json.load(open(f"{run}/metrics.json"))["03_clustering"]["subsets"]
    return {s: m[s]["val"]["ari"]["values"] for s in ("A", "B", "C")}


def wall_s(log: str) -> float:
    text = open(log).read()
    h = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (?:(\d+):)?(\d+):([\d.]+)", text)
    if not h:
        raise SystemExit(f"{log}: no 'Elapsed (wall clock)' line")
    return int(h.group(1) or 0) * 3600 + int(h.group(2)) * 60 + float(h.group(3))


def main(ref: str, a_run: str, a_log: str, b_run: str, b_log: str) -> None:
    rows = {"ref": (val_ari(ref), None), "A": (val_ari(a_run), wall_s(a_log)), "B": (val_ari(b_run), wall_s(b_log))}
    means = {}
    for name, (v, secs) in rows.items():
        per = {s: sum(x) / len(x) for s, x in v.items()}
        means[name] = sum(per.values()) / 3
        t = f"{int(secs // 60)} min {secs % 60:.0f} s" if secs is not None else "-"
        print(f"{name}: " + " | ".join(f"{s} {[round(x, 3) for x in v[s]]} mean {per[s]:.3f}" for s in v)
              + f" | mean over subsets {means[name]:.3f} | study {t}")
    for name, run in (("ref", ref), ("A", a_run), ("B", b_run)):  # added after the verdict (see the docstring)
        cs = json.load(open(f"{run}/metrics.json"))["07_cross_scene"]["result"]
        k6 = cs["ks"].index(6)
        print(f"{name} cross-scene val R at K = 6, mean on other subsets: "
              + ", ".join(f"{r} {cs['sweep'][r][k6]:.3f}" for r in cs["rows"]))
    eligible = [n for n in ("A", "B") if rows[n][1] <= 14 * 60]
    print("eligible (<= 14 min 0 s):", eligible or "none")
    if not eligible:
        print("verdict: neither is adopted")
    elif len(eligible) == 1:
        print(f"verdict: {eligible[0]}")
    else:
        print("verdict:", "B" if means["B"] >= means["A"] - 0.005 else "A")


if __name__ == "__main__":
    main(*sys.argv[1:6])
