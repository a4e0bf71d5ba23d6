"""Training-step time of the encoder with its maps in the default (NCHW) layout and channels-last, in one run.

    PYTHONPATH=. .venv/bin/python docs/experiments/channels_last_bench.py [--reps 5] [--steps 10]

Three model sizes: the quick profile's main model (alexnet, 32 px, 32 queries x (2 + 16) = 576 patches a step), its
cross-scene variants (the same model, 16 x (2 + 8) = 160 patches) and the real recipe's (alexnet_s2, 16 x (2 + 8) =
160 patches). One step = forward, a loss, backward, Adam. The two layouts alternate ``--reps`` times (A B A B ...),
so a drift of the machine's speed falls on both; the printed ratio is channels-last's total time over NCHW's.
Both call the encoder itself; channels-last hands it its input in that layout, which the convolutions keep. The
library runs NCHW: the change was tried and reverted (docs/experiments/README.md, sixteenth session).
"""
from __future__ import annotations

import argparse
import json
import time

import torch

from offroadlib.config import TrainConfig
from offroadlib.method.encoder import build_model

SIZES = {"quick main (alexnet, 576 patches)": (dict(arch="alexnet", width=0.5), 576),
         "quick cross-scene (alexnet, 160 patches)": (dict(arch="alexnet", width=0.5), 160),
         "real recipe (alexnet_s2, 160 patches)": (dict(arch="alexnet_s2", width=0.5), 160)}


def step_time(kw: dict, n_patches: int, channels_last: bool, steps: int) -> float:
    torch.manual_seed(0)
    model = build_model(TrainConfig(input_size=32, dim=64, **kw))
    opt = torch.optim.Adam(model.parameters(), 1e-3, foreach=True)
    x = torch.rand(n_patches, 6, 32, 32, generator=torch.Generator().manual_seed(1))
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    w = torch.linspace(-1, 1, n_patches)
    for i in range(steps + 2):  # 2 warm-up steps
        if i == 2:
            t0 = time.perf_counter()
        z = model(x)
        loss = (z[:, 0] * w).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return (time.perf_counter() - t0) / steps


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--steps", type=int, default=10)
    a = p.parse_args()
    print(json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(),
                      "cpu_capability": torch.backends.cpu.get_cpu_capability()}))
    for name, (kw, n) in SIZES.items():
        t = {False: [], True: []}
        for _ in range(a.reps):
            for cl in (False, True):
                t[cl].append(step_time(kw, n, cl, a.steps))
        print(f"{name}: NCHW {1000 * sum(t[False]) / a.reps:.0f} ms/step, channels-last "
              f"{1000 * sum(t[True]) / a.reps:.0f} ms/step, ratio {sum(t[True]) / sum(t[False]):.2f} "
              f"(per rep: {', '.join(f'{c / b:.2f}' for b, c in zip(t[False], t[True]))})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
