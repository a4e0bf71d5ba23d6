"""A tiny synthetic drive and a tiny trained run folder, shared by the own-drive tests (session scope)."""
from __future__ import annotations

from pathlib import Path

import pytest


def make_run(manifest_path: Path, out: Path, steps: int = 4, k: int = 4) -> Path:
    """Train a tiny encoder on the manifest's anchors into ``out/model`` and fit ``k`` centres into
    ``out/clusters/centres.npz`` (the run-folder contract), in seconds."""
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.cluster import save_centres
    from offroadlib.inference.exact import exact_embed_fn
    from offroadlib.evaluation.evaluate import train_centres
    from offroadlib.data.manifest import load_manifest
    from offroadlib.config import TrainConfig
    from offroadlib.method.train import train

    m = load_manifest(manifest_path)
    cfg = TrainConfig(fg_size=8, input_size=32, width=0.25, dim=16, batch_size=4, n_neg=2, steps=steps,
                      steps_per_epoch=steps, jitter=4, ema=0.0, seed=0)
    train(m, cfg, out / "model", progress=False)
    model, cfg = load_model(out / "model")
    centres, _ = train_centres(exact_embed_fn(model, cfg), m, k=k, seed=0)
    save_centres(out / "clusters" / "centres.npz", centres, {"k": k, "image_width": m.calibration.width})
    return out


@pytest.fixture(scope="session")
def tiny_drive(tmp_path_factory):
    """``(manifest path, run folder)``: 6 synthetic frames of 160x96 with LiDAR, poses, masks, anchors."""
    from offroadlib.data.synth import generate

    root = tmp_path_factory.mktemp("drive")
    man = generate("A", 6, 0, root / "A", width=160, height=96, annotated_fraction=0.5, test_fraction=0.34,
                   beams=16, azimuths=256, progress=False)
    return Path(man), make_run(Path(man), root / "run")
