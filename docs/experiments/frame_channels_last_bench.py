"""Training-step time of the whole-frame network (lite0, the real recipe's default) in NCHW and channels-last, one run.

    PYTHONPATH=. .venv/bin/python docs/experiments/frame_channels_last_bench.py [--reps 4] [--steps 6]

One step is what ``offroadlib.method.frame_train`` does for 4 frames: the network on a ``(4, 3, 256, 480)`` batch
(YCOR's crops, ``crop_height`` of 480 px at 1024 x 544), bf16 autocast where the CPU has it, a loss on the map,
backward, Adam with the backbone's own learning rate. The two layouts alternate ``--reps`` times (A B A B ...), so a
drift of the machine's speed falls on both; the ratio printed is channels-last's total over NCHW's. Channels-last
converts the network's weights and hands it its input in that layout. The ImageNet weights are loaded, so the
depthwise convolutions are the real ones. The values of the two layouts agree to float rounding (printed: the
largest relative difference of one forward's map).
"""
from __future__ import annotations

import argparse
import json
import time

import torch

from offroadlib.config import FrameConfig
from offroadlib.method.frame_net import FrameNet
from offroadlib.method.lite0 import load_imagenet


def build(channels_last: bool, backbone: str) -> tuple[FrameNet, torch.optim.Optimizer]:
    torch.manual_seed(0)
    net = FrameNet(FrameConfig(backbone=backbone))
    load_imagenet(net.lite)
    if channels_last:
        net = net.to(memory_format=torch.channels_last)
    back = [p for n, p in net.named_parameters() if n.startswith("lite.")]
    rest = [p for n, p in net.named_parameters() if not n.startswith("lite.")]
    return net.train(), torch.optim.Adam([{"params": rest}, {"params": back, "lr": 1e-4}], lr=1e-3)


def step_time(channels_last: bool, steps: int, bf16: bool, backbone: str) -> float:
    net, opt = build(channels_last, backbone)
    x = torch.rand(4, 3, 256, 480, generator=torch.Generator().manual_seed(1))
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    return timed_steps(net, opt, x, steps, bf16)


def timed_steps(net: torch.nn.Module, opt: torch.optim.Optimizer, x: torch.Tensor, steps: int, bf16: bool) -> float:
    """Seconds of ``steps`` training steps of ``net`` on ``x`` (a loss on its map, backward, ``opt``), after one
    warm-up step."""
    for i in range(steps + 1):  # 1 warm-up step
        if i == 1:
            t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            fmap = net(x)
        loss = fmap.float().square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return time.perf_counter() - t0


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--reps", type=int, default=4)
    p.add_argument("--steps", type=int, default=6)
    p.add_argument("--fp32", action="store_true", help="no bf16 autocast")
    p.add_argument("--backbone", default="lite0")
    a = p.parse_args()
    bf16 = not a.fp32
    with torch.no_grad():
        x = torch.rand(1, 3, 256, 480, generator=torch.Generator().manual_seed(2))
        ref = build(False, a.backbone)[0].eval()(x)
        alt = build(True, a.backbone)[0].eval()(x.contiguous(memory_format=torch.channels_last))
    diff = float((alt - ref).norm() / ref.norm())
    times = {"nchw": [], "channels_last": []}
    for _ in range(a.reps):
        for name in times:
            times[name].append(step_time(name == "channels_last", a.steps, bf16, a.backbone))
    tot = {k: sum(v) for k, v in times.items()}
    print(json.dumps({"backbone": a.backbone, "bf16": bf16, "steps": a.steps, "reps": a.reps,
                      "threads": torch.get_num_threads(),
                      "s_per_step": {k: v / (a.steps * a.reps) for k, v in tot.items()},
                      "ratio_channels_last_over_nchw": tot["channels_last"] / tot["nchw"],
                      "forward_relative_difference": diff}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
