"""Reproduce the open run-to-run variation of training floats on 2 threads (README, Reproducibility).

One tiny training (config and manifest of a tiny-profile run: RUN/model/model.json, DATA/A/manifest.yaml)
in a fresh process; N is the size of a bytearray allocated before the imports (a heap shift), CLONE=1
clones every torch.from_numpy tensor into torch's aligned memory. Run it several times:

    for i in 1 2 3 4 5; do PYTHONPATH=. .venv/bin/python docs/experiments/layout_repro.py 0 RUN DATA; done

2026-12-15, 2 cores, commit 2793e71: runs with the same arguments ended at a final loss of 1.387146 (most
runs), 1.336259 or 1.790096; neither N, CLONE, PYTHONHASHSEED nor `setarch -R` decided which, and
torch.use_deterministic_algorithms(True) flagged no operation. OMP_NUM_THREADS=1: 5 of 5 runs agreed.

Cause (same day): the first difference is Adam's first step, whose sqrt over the first layer's 34,848-element
second moment (MKL VML, split over 2 OpenMP threads) left the main thread's half at ~12 bits in a deviant
process. offroadlib.device.warm_vml() (run at import) calls every VML function serially first. 60 runs
interleaved with commit 2369595 (before the fix): before 2 of 30 ended at 1.336259, after 30 of 30 at 1.387146.
"""
import os, sys
junk = [bytearray(int(sys.argv[1]))]  # noqa: F841  (kept alive: it is the heap shift)
import torch
if os.environ.get("CLONE"):
    _f = torch.from_numpy
    torch.from_numpy = lambda a: _f(a).clone()
import json, tempfile
from pathlib import Path
from offroadlib.config import TrainConfig
from offroadlib.data.manifest import load_manifest
from offroadlib.method.train import train
cfg = TrainConfig.from_dict(json.load(open(sys.argv[2] + '/model/model.json'))['config'])
m = load_manifest(sys.argv[3] + '/A/manifest.yaml')
r = train(m, cfg, Path(tempfile.mkdtemp()) / "m", progress=False)
print(os.environ.get("CLONE"), sys.argv[1:], r.history[-1]["loss"], flush=True)
