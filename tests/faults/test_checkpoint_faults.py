"""Untrusted model files: checkpoints (weights_only), safetensors + model.json, centres (.npz, no pickles).

The crafted payloads would create a marker file if anything unpickled them; each test asserts the
load is refused with an OffroadError naming the file and that the marker does not exist.
"""
from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from offroadlib.method.checkpoint import CHECKPOINT_FORMAT, load_checkpoint, load_model, save_checkpoint, save_model
from offroadlib.method.cluster import load_centres, save_centres
from offroadlib.config import TrainConfig
from offroadlib.method.encoder import build_model

TINY = dict(dim=8, width=0.0625, input_size=32)


class Payload:
    """Unpickling this creates ``marker`` (``open(marker, 'w')``): proof that code ran."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture
def run(tmp_path):
    """A run folder with a valid tiny model (model.safetensors, model.json) and checkpoint.pt."""
    cfg = TrainConfig(**TINY)
    model = build_model(cfg)
    d = tmp_path / "run"
    save_model(d, model, cfg.to_dict())
    save_checkpoint(d / "checkpoint.pt", {"model": model.state_dict(), "config": cfg.to_dict(), "epoch": 1})
    return d


def test_valid_files_load(run):
    m, cfg = load_model(run)
    assert cfg.dim == 8 and not m.training
    m2, _ = load_model(run / "checkpoint.pt")
    for (k, a), (_, b) in zip(m.state_dict().items(), m2.state_dict().items()):
        assert torch.equal(a, b), k


@pytest.mark.parametrize("kind", ["raw pickle", "torch.save zip", "nested in plain dict"])
def test_crafted_pickle_is_refused_unexecuted(tmp_path, fault, kind):
    marker = tmp_path / "PWNED"
    ck = tmp_path / "checkpoint.pt"
    if kind == "raw pickle":
        ck.write_bytes(pickle.dumps({"format": CHECKPOINT_FORMAT, "model": Payload(marker)}))
    elif kind == "torch.save zip":
        torch.save(Payload(marker), ck)
    else:
        torch.save({"format": CHECKPOINT_FORMAT, "model": {"w": torch.zeros(2)}, "config": {"x": Payload(marker)}}, ck)
    assert not marker.exists()
    fault.refuses(lambda: load_checkpoint(ck), ["checkpoint.pt", "refused"], watch=[tmp_path], name=f"{kind} checkpoint")
    fault.refuses(lambda: load_model(ck), ["checkpoint.pt", "refused"], watch=[tmp_path], name=f"{kind} via load_model")
    assert not marker.exists(), "the payload ran"


def test_crafted_checkpoint_refused_by_train_resume(dataset, tmp_path, fault):
    marker = tmp_path / "PWNED"
    out = tmp_path / "out"
    out.mkdir()
    torch.save(Payload(marker), out / "checkpoint.pt")
    fault.cli_refuses(["train", "--manifest", dataset, "--out", out, "--resume", "--no-progress",
                       *sum((["--set", f"{k}={v}"] for k, v in TINY.items()), []), "--set", "device=cpu"],
                      ["checkpoint.pt", "refused"], watch=[tmp_path], name="train --resume with a crafted pickle")
    assert not marker.exists()


def _truncate(p: Path, n: int | None = None) -> None:
    b = p.read_bytes()
    p.write_bytes(b[: len(b) // 2 if n is None else n])


@pytest.mark.parametrize("case", ["truncated", "empty", "random bytes", "plain list", "foreign dict", "text"])
def test_malformed_checkpoint_refused(run, fault, case):
    ck = run / "checkpoint.pt"
    if case == "truncated":
        _truncate(ck)
    elif case == "empty":
        ck.write_bytes(b"")
    elif case == "random bytes":
        ck.write_bytes(np.random.default_rng(0).bytes(4096))
    elif case == "plain list":
        torch.save([1, 2, 3], ck)
    elif case == "foreign dict":
        torch.save({"state_dict": {"w": torch.zeros(2)}}, ck)
    else:
        ck.write_text("not a checkpoint\n")
    fault.refuses(lambda: load_checkpoint(ck), ["checkpoint.pt"], watch=[run.parent], name=f"{case} checkpoint")


@pytest.mark.parametrize("missing", ["model", "config"])
def test_checkpoint_missing_key_refused(run, fault, missing):
    ck = run / "checkpoint.pt"
    d = load_checkpoint(ck)
    d.pop(missing)
    torch.save(d, ck)
    (run / "model.safetensors").unlink()
    fault.refuses(lambda: load_model(run), ["checkpoint.pt", missing], watch=[run.parent], name=f"checkpoint without {missing}")


def test_checkpoint_config_refused(run, fault):
    ck = run / "checkpoint.pt"
    d = load_checkpoint(ck)
    d["config"] = {**d["config"], "dim": "big"}
    torch.save(d, ck)
    fault.refuses(lambda: load_model(ck), ["dim"], watch=[run.parent], name="checkpoint config of the wrong type")


SAFETENSORS_CASES = ["truncated", "random bytes", "missing tensor", "extra tensor", "wrong shape", "no model.json",
                     "model.json malformed", "model.json a list", "model.json without config", "config unknown key",
                     "config wrong type", "config invalid value", "config other encoder"]


@pytest.mark.parametrize("case", SAFETENSORS_CASES)
def test_malformed_model_files_refused(run, fault, case):
    st, js = run / "model.safetensors", run / "model.json"
    meta = json.loads(js.read_text())
    names = []
    if case == "truncated":
        _truncate(st)
        names = ["model.safetensors", "safetensors"]
    elif case == "random bytes":
        st.write_bytes(np.random.default_rng(1).bytes(2048))
        names = ["model.safetensors"]
    elif case in ("missing tensor", "extra tensor", "wrong shape"):
        t = load_file(str(st))
        k0 = sorted(t)[0]
        if case == "missing tensor":
            t.pop(k0)
        elif case == "extra tensor":
            t["evil.weight"] = torch.zeros(3)
        else:
            t[k0] = torch.zeros(*[s + 1 for s in t[k0].shape])
        save_file(t, str(st))
        names = ["model.safetensors", "do not match"]
    elif case == "no model.json":
        js.unlink()
        names = ["model.json", "not found"]
    elif case == "model.json malformed":
        js.write_text('{"config": {')
        names = ["model.json", "malformed JSON"]
    elif case == "model.json a list":
        js.write_text("[1, 2]")
        names = ["model.json", "config"]
    elif case == "model.json without config":
        js.write_text(json.dumps({"format": "offroadlib-model-1"}))
        names = ["model.json", "config"]
    elif case == "config unknown key":
        meta["config"]["temperature"] = 0.1
        js.write_text(json.dumps(meta))
        names = ["temperature"]
    elif case == "config wrong type":
        meta["config"]["dim"] = "big"
        js.write_text(json.dumps(meta))
        names = ["dim"]
    elif case == "config invalid value":
        meta["config"]["tau"] = 0.0
        js.write_text(json.dumps(meta))
        names = ["tau"]
    else:
        meta["config"]["dim"] = 16
        js.write_text(json.dumps(meta))
        names = ["model.safetensors", "do not match"]
    fault.refuses(lambda: load_model(run), names, watch=[run.parent], name=f"model files: {case}")


@pytest.mark.parametrize("key,value", [("dim", "big"), ("tau", 0.0)])
def test_model_config_error_names_the_file(run, fault, key, value):
    js = run / "model.json"
    meta = json.loads(js.read_text())
    meta["config"][key] = value
    js.write_text(json.dumps(meta))
    fault.refuses(lambda: load_model(run), ["model.json", key], watch=[run.parent], name=f"model.json {key}={value!r} names file")


def test_no_model_in_folder(tmp_path, fault):
    (tmp_path / "empty").mkdir()
    fault.refuses(lambda: load_model(tmp_path / "empty"), ["checkpoint.pt", "not found"], watch=[tmp_path], name="empty run folder")
    fault.refuses(lambda: load_model(tmp_path / "nope.safetensors"), ["nope"], watch=[tmp_path], name="missing safetensors")


# --- cluster centres (.npz without pickles) ------------------------------------------------------------
@pytest.mark.parametrize("case", ["pickled object array", "NaN centres", "wrong key", "1-D centres",
                                  "truncated", "text"])
def test_malformed_centres_refused(tmp_path, fault, case):
    p = tmp_path / "centres.npz"
    marker = tmp_path / "PWNED"
    if case == "pickled object array":
        np.savez(p, centres=np.array([Payload(marker)], dtype=object), meta_json=np.array("{}"))
    elif case == "NaN centres":
        np.savez(p, centres=np.full((3, 4), np.nan, np.float32), meta_json=np.array("{}"))
    elif case == "wrong key":
        np.savez(p, weights=np.zeros((3, 4), np.float32))
    elif case == "1-D centres":
        np.savez(p, centres=np.zeros(4, np.float32), meta_json=np.array("{}"))
    elif case == "truncated":
        save_centres(p, np.eye(3, 4))
        _truncate(p, 60)
    else:
        p.write_text("centres")
    fault.refuses(lambda: load_centres(p), ["centres.npz"], watch=[tmp_path], name=f"centres: {case}")
    assert not marker.exists()
