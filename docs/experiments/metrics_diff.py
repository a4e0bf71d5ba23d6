"""Compare two runs' ``metrics.json`` leaf by leaf: ``python docs/experiments/metrics_diff.py RUN_A RUN_B``.

Prints how many numeric leaves agree to the last digit, the leaves that differ (timings apart: a key
that names seconds, a rate or a wall time is a measurement of the machine, not of the method), and
the keys only one run has. Exit status 0 when every non-timing leaf is identical, 1 otherwise.
Used for issue 12's "quick-study metrics identical before and after" check.
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

TIMING = re.compile(r"(second|_s$|_s\.|_s_|fps|per_s|wall|elapsed|rate|_ms)", re.I)


def leaves(d, prefix=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from leaves(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from leaves(v, f"{prefix}[{i}]")
    else:
        yield prefix, d


def main(a: str, b: str) -> int:
    la = dict(leaves(json.loads((Path(a) / "metrics.json").read_text())))
    lb = dict(leaves(json.loads((Path(b) / "metrics.json").read_text())))
    common = sorted(set(la) & set(lb))
    same = [k for k in common if la[k] == lb[k] or (la[k] != la[k] and lb[k] != lb[k])]  # NaN == NaN here
    diff = [k for k in common if k not in same]
    timing = [k for k in diff if TIMING.search(k)]
    real = [k for k in diff if k not in timing]
    print(f"{len(common)} common leaves: {len(same)} identical, {len(timing)} timings differ, {len(real)} other differ")
    for k in real:
        print(f"  DIFFERS {k}: {la[k]!r} vs {lb[k]!r}")
    for k in timing[:20]:
        print(f"  timing  {k}: {la[k]!r} vs {lb[k]!r}")
    if len(timing) > 20:
        print(f"  ... {len(timing) - 20} more timing leaves")
    only = sorted(set(la) ^ set(lb))
    for k in only:
        print(f"  only in {'A' if k in la else 'B'}: {k}")
    return 0 if not real and not only else 1


if __name__ == "__main__":
    raise SystemExit(main(*sys.argv[1:3]))
