"""Checkpoints and model files, written atomically and read without unpickling arbitrary objects.

- ``checkpoint.pt``: a plain dict of tensors, numbers, strings, lists and dicts (weights, optimiser
  state, RNG states, epoch, step, history, config, manifest hashes, git commit), written with
  ``torch.save`` to a temporary file and ``os.replace``-d into place; read back only with
  ``torch.load(weights_only=True)``, which refuses any pickled object that is not such plain data
  (a crafted payload raises :class:`~offroadlib.errors.OffroadError` before anything runs).
- ``model.safetensors`` + ``model.json``: the final weights (safetensors holds tensors only) and the
  config (a :class:`~offroadlib.config.TrainConfig`, or an :class:`~offroadlib.config.EncoderConfig`),
  everything :func:`load_model` needs.

Files of the first formats (``offroadlib-checkpoint-1``, ``offroadlib-model-1``: flat augmentation
fields and ``epochs``) still load: their config is read through :func:`migrate_config`.
"""
from __future__ import annotations

import pickle
import warnings
from dataclasses import fields
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from ..config import AugmentConfig, TrainConfig, config_from_dict
from .encoder import build_model
from ..errors import OffroadError, fail
from ..gitinfo import git_commit
from ..io import atomic_path, read_json, write_json

__all__ = ["save_checkpoint", "load_checkpoint", "save_model", "load_model", "rng_state", "set_rng_state",
           "CHECKPOINT_FORMAT", "MODEL_FORMAT", "migrate_config"]

CHECKPOINT_FORMAT = "offroadlib-checkpoint-2"
MODEL_FORMAT = "offroadlib-model-2"
# earlier formats, read by migrating their config (migrate_config)
OLD_CHECKPOINT_FORMATS = ("offroadlib-checkpoint-1",)
OLD_MODEL_FORMATS = ("offroadlib-model-1",)


def migrate_config(d: dict[str, Any]) -> dict[str, Any]:
    """A config dict of the first file formats (``offroadlib-model-1`` / ``-checkpoint-1``) in today's
    vocabulary: ``epochs`` x ``steps_per_epoch`` -> ``steps``; the seven flat augmentation fields and
    ``augment: bool`` -> ``augment: {...}`` or ``None``; no ``arch`` -> ``"alexnet"``. Other keys pass through unchanged.

    Examples:
        >>> migrate_config({"epochs": 2, "steps_per_epoch": 3, "augment": True, "hue": 0.1})
        {'steps_per_epoch': 3, 'steps': 6, 'augment': {'hue': 0.1}}
        >>> migrate_config({"augment": False, "grey": 0.3})["augment"] is None
        True
    """
    if not isinstance(d, dict):
        return d
    out = dict(d)
    if "epochs" in out:
        epochs = out.pop("epochs")
        spe = out.get("steps_per_epoch", TrainConfig.steps_per_epoch)
        try:
            out["steps"] = int(epochs) * int(spe)
        except (TypeError, ValueError):
            out["steps"] = epochs  # left for TrainConfig.from_dict to refuse, naming the field
    if "fg_size" in out:  # written before the encoder had an ``arch``: the paper's AlexNet
        out.setdefault("arch", "alexnet")
    flat = {k: out.pop(k) for k in [f.name for f in fields(AugmentConfig)] if k in out}
    if flat or isinstance(out.get("augment"), bool):
        on = out.pop("augment", True)
        out["augment"] = flat if on is True else None if on is False else on
    return out


def rng_state(np_rng: np.random.Generator, torch_gen: torch.Generator) -> dict[str, Any]:
    """RNG states as plain data: numpy bit-generator state (ints), torch generators (uint8 tensors), python."""
    import random

    py = random.getstate()
    return {"numpy": np_rng.bit_generator.state, "torch_cpu": torch.get_rng_state(),
            "augment": torch_gen.get_state(), "python": [py[0], list(py[1]), py[2]]}


def set_rng_state(state: dict[str, Any], np_rng: np.random.Generator, torch_gen: torch.Generator) -> None:
    """Restore what :func:`rng_state` saved (in place)."""
    import random

    np_rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch_cpu"])
    torch_gen.set_state(state["augment"])
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Atomically ``torch.save`` a plain-data ``payload`` (a ``format`` key is added)."""
    with atomic_path(path) as tmp:
        torch.save({"format": CHECKPOINT_FORMAT, **payload}, tmp)
    return Path(path)


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint with ``torch.load(weights_only=True)``.

    Raises:
        OffroadError: missing file, a payload that is not plain data (refused unexecuted), or a foreign format.
    """
    path = Path(path)
    if not path.is_file():
        raise fail("checkpoint not found", path)
    try:
        with warnings.catch_warnings():  # torch warns about raw pickles before refusing them
            warnings.simplefilter("ignore", UserWarning)
            ck = torch.load(path, map_location=map_location, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, AttributeError, ValueError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise fail(f"refused to load: not a plain-data checkpoint (weights_only load failed: {first})", path) from None
    if not isinstance(ck, dict) or ck.get("format") not in (CHECKPOINT_FORMAT, *OLD_CHECKPOINT_FORMATS):
        raise fail(f"not an offroadlib checkpoint (expected format '{CHECKPOINT_FORMAT}')", path)
    if ck["format"] in OLD_CHECKPOINT_FORMATS and isinstance(ck.get("config"), dict):
        ck["config"] = migrate_config(ck["config"])
    return ck


def save_model(out_dir: str | Path, model: torch.nn.Module, config: dict[str, Any],
               extra: Optional[dict[str, Any]] = None) -> tuple[Path, Path]:
    """Write ``model.safetensors`` (weights) and ``model.json`` (``config``, a config's ``to_dict()``, +
    ``extra``) atomically."""
    out_dir = Path(out_dir)
    st, js = out_dir / "model.safetensors", out_dir / "model.json"
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    with atomic_path(st) as tmp:
        save_file(tensors, str(tmp), metadata={"format": MODEL_FORMAT})
    write_json(js, {"format": MODEL_FORMAT, "config": config, **(extra or {})})
    return st, js


def load_model(path: str | Path, device: str | torch.device = "cpu"):
    """Load a trained encoder safely: a run folder, its ``model.safetensors`` or its ``checkpoint.pt``.

    Returns:
        ``(encoder, config)``: the encoder (a :class:`~offroadlib.method.encoder.UnitEncoder`) in eval mode and
        the config it was saved with, a :class:`~offroadlib.config.TrainConfig` (or an
        :class:`~offroadlib.config.EncoderConfig`).
    Raises:
        OffroadError: no model there, or an unsafe / malformed file.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "model.safetensors" if (path / "model.safetensors").is_file() else path / "checkpoint.pt"
    if path.suffix == ".safetensors":
        meta_path = path.with_suffix(".json")
        meta = read_json(meta_path)
        if not isinstance(meta, dict) or "config" not in meta:
            raise fail("model.json has no 'config'", meta_path)
        try:
            state = load_file(str(path))
        except Exception as exc:  # safetensors raises its own error types on corrupt files
            raise fail(f"cannot read safetensors ({type(exc).__name__}: {exc})", path) from None
        cfg_dict, cfg_file = meta["config"], meta_path
        if meta.get("format") in OLD_MODEL_FORMATS:
            cfg_dict = migrate_config(cfg_dict)
    else:
        ck = load_checkpoint(path)
        missing = [k for k in ("model", "config") if not isinstance(ck.get(k), dict)]
        if missing:
            raise fail(f"checkpoint has no {' / '.join(repr(k) for k in missing)} mapping", path, None, missing[0])
        state, cfg_dict, cfg_file = ck["model"], ck["config"], path
    if not isinstance(cfg_dict, dict):
        raise fail(f"'config' must be a mapping, got {type(cfg_dict).__name__}", cfg_file, None, "config")
    try:
        cfg = config_from_dict(cfg_dict)
    except OffroadError as exc:
        raise fail(str(exc), cfg_file, None, "config") from None
    model = build_model(cfg)
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise fail(f"weights do not match the config's encoder ({str(exc).splitlines()[0]})", path) from None
    return model.to(device).eval(), cfg

