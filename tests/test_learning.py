"""Learning must happen: a briefly trained encoder beats its own random initialisation on anchors of
a NEW drive (another world of the same subset), through the study's own evaluation API.

Measured when written (2 shared Xeon cores, 128x72 frames, 20 steps of 8 queries, K = 6, 4 new-drive
frames): trained R 0.841 / ARI 0.625 vs random-init R 0.670 / ARI 0.185 for seed 0 (seeds 1, 2:
ARI 0.608 / 0.567 vs 0.362 / 0.028). The margins asserted below are about half of the seed-0 gaps,
so a broken loss, sampler, optimiser or augmentation (a model that does not learn) fails the test.

20 steps proved too few off that machine: on an AMD EPYC (2 cores) seed 0 reached ARI 0.574 with 2 threads
and 0.517 with 1 (the thread count an earlier test leaves set), against a random-init 0.321 there: a gap of
0.20-0.25, on the margin. At 40 steps, one thread pinned, seeds 0-3 there: trained ARI 0.751 / 0.607 / 0.610 /
0.705 vs random-init 0.321 / 0.282 / 0.050 / 0.219 (gaps 0.33-0.56); with 2 threads the smallest gap was 0.29.
"""
from __future__ import annotations

import numpy as np
import pytest

from offroadlib.evaluation import evaluate as ev
from offroadlib.evaluation.baselines import random_encoder
from offroadlib.data.manifest import load_manifest
from offroadlib.data.synth import generate_drives
from offroadlib.config import TrainConfig
from offroadlib.method.train import train

R_MARGIN, ARI_MARGIN = 0.08, 0.2


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    d = tmp_path_factory.mktemp("learning")
    p = generate_drives("A", 8, 0, d, {"test": {"seed": 2, "frames": 4}}, width=128, height=72,
                        annotated_fraction=4 / 8, test_fraction=1 / 8, lidar=False, depth=False, progress=False)
    return load_manifest(p)


def _new_drive_scores(model, cfg, m):
    fn = ev.encoder_embed_fn(model, cfg)
    centres, _ = ev.train_centres(fn, m, 6, 0)
    return ev.anchor_scores(ev.embed_anchors(fn, m, "test", drive="new_drive"), centres)


def test_trained_encoder_beats_random_init_on_a_new_drive(drives, tmp_path):
    cfg = TrainConfig(fg_size=16, bg_scale=4.0, input_size=32, n_neg=8, batch_size=8, steps_per_epoch=10, steps=40,
                      dim=32, width=0.25, jitter=8.0, seed=0, device="cpu", num_threads=1)
    res = train(drives, cfg, tmp_path / "run", progress=False)
    loss = np.array([h["loss"] for h in res.history])
    assert loss[-5:].mean() < loss[:5].mean()
    trained = _new_drive_scores(res.model, cfg, drives)
    rand = _new_drive_scores(random_encoder(cfg, 0), cfg, drives)
    assert trained["n_frames"] == rand["n_frames"] >= 3
    assert trained["accuracy"] > rand["accuracy"] + R_MARGIN, (trained["accuracy"], rand["accuracy"])
    assert trained["ari"] > rand["ari"] + ARI_MARGIN, (trained["ari"], rand["ari"])
