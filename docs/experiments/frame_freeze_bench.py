"""Training-step time of the whole-frame network (lite0) with its leading stages frozen (``FrameConfig.freeze``).

    PYTHONPATH=. .venv/bin/python docs/experiments/frame_freeze_bench.py [--reps 3] [--steps 5] [--levels 0 1 2 3]

One step is what ``offroadlib.method.frame_train`` does for 4 frames: the network on a ``(4, 3, 256, 480)`` batch
(YCOR's crops), bf16 autocast where the CPU has it, a loss on the map, backward, Adam over the parameters that are
not frozen (the backbone's at a tenth of the head's rate). The levels alternate ``--reps`` times (0 1 2 3 0 1 2 3
...), so a drift of the machine's speed falls on each; the ratios printed are each level's total over level 0's.
"""
from __future__ import annotations

import argparse
import json

import torch
from frame_channels_last_bench import timed_steps

from offroadlib.config import FrameConfig
from offroadlib.device import bf16_supported
from offroadlib.method.frame_net import FrameNet
from offroadlib.method.lite0 import load_imagenet


def step_time(freeze: int, steps: int, bf16: bool) -> float:
    torch.manual_seed(0)
    net = FrameNet(FrameConfig(backbone="lite0", freeze=freeze))
    load_imagenet(net.lite)
    back = [p for n, p in net.named_parameters() if n.startswith("lite.") and p.requires_grad]
    rest = [p for n, p in net.named_parameters() if not n.startswith("lite.")]
    opt = torch.optim.Adam([{"params": rest}] + ([{"params": back, "lr": 1e-4}] if back else []), lr=1e-3)
    net.train()
    x = torch.rand(4, 3, 256, 480, generator=torch.Generator().manual_seed(1))
    return timed_steps(net, opt, x, steps, bf16)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2, 3])
    a = p.parse_args()
    bf16 = bf16_supported()
    times: dict[int, list[float]] = {k: [] for k in a.levels}
    for _ in range(a.reps):
        for k in times:
            times[k].append(step_time(k, a.steps, bf16))
    tot = {k: sum(v) for k, v in times.items()}
    base = tot.get(0, tot[a.levels[0]])
    print(json.dumps({"bf16": bf16, "steps": a.steps, "reps": a.reps, "threads": torch.get_num_threads(),
                      "s_per_step": {k: round(v / (a.steps * a.reps), 4) for k, v in tot.items()},
                      "ratio_over_level_0": {k: round(v / base, 3) for k, v in tot.items()}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
