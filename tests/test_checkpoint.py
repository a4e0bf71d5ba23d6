"""Checkpoints: plain-data round trip, safe loading (a crafted pickle is refused unexecuted), model files."""
from __future__ import annotations

import os
import pickle

import numpy as np
import pytest
import torch

from offroadlib.method.checkpoint import (CHECKPOINT_FORMAT, load_checkpoint, load_model, rng_state, save_checkpoint,
                                   save_model, set_rng_state)
from offroadlib.errors import OffroadError
from offroadlib.config import TrainConfig
from offroadlib.method.encoder import build_model


class _Evil:
    """Unpickling this would create a file (the proof that code ran)."""

    def __init__(self, target: str) -> None:
        self.target = target

    def __reduce__(self):
        return (os.mkdir, (self.target,))


def test_crafted_pickle_is_refused_without_running(tmp_path):
    target = tmp_path / "pwned"
    path = tmp_path / "checkpoint.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "model": _Evil(str(target))}, path)
    with pytest.raises(OffroadError, match="refused to load"):
        load_checkpoint(path)
    assert not target.exists()
    with open(path, "wb") as fh:  # a raw pickle (not torch's zip format) too
        pickle.dump(_Evil(str(target)), fh)
    with pytest.raises(OffroadError, match="refused to load"):
        load_checkpoint(path)
    with pytest.raises(OffroadError):
        load_model(path)
    assert not target.exists()


def test_roundtrip_plain_data_and_rng(tmp_path):
    rng, gen = np.random.default_rng(3), torch.Generator().manual_seed(4)
    rng.random(5)
    st = rng_state(rng, gen)
    path = save_checkpoint(tmp_path / "c.pt", {"epoch": 2, "rng": st, "history": [{"loss": 1.5}],
                                               "t": torch.arange(3)})
    ck = load_checkpoint(path)
    assert ck["epoch"] == 2 and ck["history"] == [{"loss": 1.5}] and torch.equal(ck["t"], torch.arange(3))
    want = (rng.random(4), torch.rand(3, generator=gen), torch.rand(2))
    rng2, gen2 = np.random.default_rng(0), torch.Generator()
    set_rng_state(ck["rng"], rng2, gen2)
    got = (rng2.random(4), torch.rand(3, generator=gen2), torch.rand(2))
    assert np.array_equal(want[0], got[0]) and torch.equal(want[1], got[1]) and torch.equal(want[2], got[2])
    assert not list(tmp_path.glob(".*.tmp*"))  # no temporary file left behind


def test_foreign_and_missing(tmp_path):
    torch.save({"weights": torch.zeros(2)}, tmp_path / "x.pt")
    with pytest.raises(OffroadError, match="not an offroadlib checkpoint"):
        load_checkpoint(tmp_path / "x.pt")
    with pytest.raises(OffroadError, match="not found"):
        load_checkpoint(tmp_path / "nothing.pt")


def test_save_and_load_model(tmp_path):
    cfg = TrainConfig(dim=8, width=0.125, input_size=32, bg_scale=None)
    torch.manual_seed(0)
    m = build_model(cfg)
    save_model(tmp_path, m, cfg.to_dict())
    m2, cfg2 = load_model(tmp_path)
    assert cfg2 == cfg and not m2.training
    x = torch.rand(3, 3, 32, 32)
    assert torch.equal(m.eval()(x), m2(x))
    other = TrainConfig(dim=16, width=0.125, input_size=32, bg_scale=None).to_dict()
    save_model(tmp_path / "bad", m, other)
    with pytest.raises(OffroadError, match="do not match"):
        load_model(tmp_path / "bad")
