"""A synthetic subset as separate drives: training, validation and test drives in other worlds.

The training drive (world ``seed``) carries the training frames and the paper-style held-out frames
("same drive, other frames": 1-2 m from a training frame). The validation and test drives are drives
through *other worlds* of the same subset style (world seeds ``val.seed`` and ``test.seed``), so no
place of a validation or test frame was ever seen in training. One manifest lists all frames: each
frame records its ``split`` (train / val / test) and its drive (``sequence``, ``<subset><world seed>``);
the other drives' files sit in ``val/`` and ``test/`` beside the training drive's. The ground-truth
map is the training drive's world (notebook 06 maps that drive).

Layout of ``out_dir``: the training drive as :func:`~offroadlib.data.synth.generate.generate` writes it,
plus ``val/`` and ``test/`` (each a complete single-drive dataset), and ``manifest.yaml`` over all.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional

from ...errors import OffroadError, fail
from ...io import read_yaml
from ..manifest import load_manifest, save_manifest
from .generate import generate

__all__ = ["generate_drives", "generate_from_recipe", "DRIVE_KEYS", "RECIPE_KEYS"]

DRIVE_KEYS = {"seed", "frames", "annotated"}
RECIPE_KEYS = {"subset", "frames", "seed", "width", "height", "annotated_fraction", "test_fraction",
               "anchors_per_frame", "box_size", "beams", "azimuths", "lidar", "depth", "description",
               "drives"}


def _check(name: str, d: Mapping[str, Any], base_seed: int) -> dict[str, int]:
    if not isinstance(d, Mapping):
        raise fail(f"drive '{name}' must be a mapping with seed, frames (and annotated), got {d!r}", None, None, name)
    bad = set(d) - DRIVE_KEYS
    if bad:
        raise fail(f"drive '{name}': unknown keys {sorted(bad)} (known: {sorted(DRIVE_KEYS)})", None, None, name)
    out = {k: d[k] for k in DRIVE_KEYS if k in d}
    for k, v in out.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if k == "seed" else 1):
            raise fail(f"drive '{name}': {k} must be an integer >= {0 if k == 'seed' else 1}, got {v!r}",
                       None, None, f"{name}.{k}")
    if "seed" not in out or "frames" not in out:
        raise fail(f"drive '{name}' needs 'seed' and 'frames'", None, None, name)
    if out["seed"] == base_seed:
        raise fail(f"drive '{name}' uses the training world seed {base_seed}: it must be another world",
                   None, None, f"{name}.seed")
    out.setdefault("annotated", out["frames"])
    if out["annotated"] > out["frames"]:
        raise fail(f"drive '{name}': annotated {out['annotated']} > frames {out['frames']}", None, None, name)
    return out


def generate_drives(subset: str, frames: int, seed: int, out_dir: str | Path,
                    drives: Optional[Mapping[str, Mapping[str, Any]]] = None, **kw: Any) -> Path:
    """Generate the training drive (``frames`` frames of world ``seed``) and the ``drives``
    (``{"val": {"seed", "frames", "annotated"}, "test": {...}}``) into ``out_dir``; returns the manifest.

    ``kw`` go to :func:`~offroadlib.data.synth.generate.generate` for every drive (image size, LiDAR, ...);
    ``annotated_fraction`` / ``test_fraction`` apply to the training drive only. In the other drives
    ``annotated`` frames (default all; those with >= 2 labels) carry anchors and take the drive's
    split; the drive's other frames take the split too (a place, not a frame, is held out); frame ids
    there are ``<split>-<index>``.

    Raises:
        OffroadError: a drive that is not ``val`` or ``test``, reuses the training world, or has bad sizes.
    """
    out = Path(out_dir)
    drives = dict(drives or {})
    for name in drives:
        if name not in ("val", "test"):
            raise fail(f"unknown drive '{name}' (known: val, test)", None, None, "drives")
    specs = {name: _check(name, d, int(seed)) for name, d in drives.items()}
    path = Path(generate(subset, frames, seed, out, **kw))
    main = load_manifest(path)
    other = {k: v for k, v in kw.items() if k not in ("annotated_fraction", "test_fraction")}
    frames_out = list(main.frames)
    for name, spec in specs.items():
        sub = load_manifest(generate(subset, spec["frames"], spec["seed"], out / name,
                                     annotated_fraction=0.0, test_fraction=spec["annotated"] / spec["frames"],
                                     **other))
        for f in sub.frames:
            upd: dict[str, Any] = {"id": f"{name}-{f.id}", "image": f"{name}/{f.image}", "split": name}
            for k in ("mask", "lidar", "lidar_labels"):
                if getattr(f, k):
                    upd[k] = f"{name}/{getattr(f, k)}"
            if f.depth is not None:
                upd["depth"] = f.depth.model_copy(update={"path": f"{name}/{f.depth.path}"})
            frames_out.append(f.model_copy(update=upd))
    save_manifest(main.model_copy(update={"frames": frames_out}), out / "manifest.yaml")
    return Path(load_manifest(out / "manifest.yaml").path)


def generate_from_recipe(recipe_path: str | Path, out_dir: str | Path, **overrides: Any) -> Path:
    """Generate the dataset a recipe YAML describes (see ``data_manifests/synthetic_*.yaml``) into ``out_dir``.

    ``overrides`` replace recipe values (e.g. ``frames=6`` for a test). ``drives`` (``val`` / ``test``:
    ``seed``, ``frames``, ``annotated``) add validation and test drives in other worlds
    (:func:`generate_drives`). Returns the manifest path.
    """
    recipe = read_yaml(recipe_path)
    if not isinstance(recipe, dict) or "subset" not in recipe:
        raise fail("a synthetic recipe is a mapping with at least 'subset'", recipe_path)
    bad = set(recipe) - RECIPE_KEYS
    if bad:
        raise fail(f"unknown recipe keys {sorted(bad)} (known: {sorted(RECIPE_KEYS)})", recipe_path)
    args = {k: v for k, v in recipe.items() if k != "description"}
    for k, v in args.items():  # recipe values are user input: check their types before use
        want = (str,) if k == "subset" else (bool,) if k == "lidar" else (int, float) if k.endswith("fraction") else \
            (dict,) if k == "drives" else (int,)
        if v is None and k in ("box_size", "drives"):
            continue
        if not isinstance(v, want) or (isinstance(v, bool) and bool not in want):
            raise fail(f"expected {' or '.join(t.__name__ for t in want)}, got {v!r}", recipe_path, None, k)
    args.update(overrides)
    args.setdefault("frames", 100)
    args.setdefault("seed", 0)
    drives = args.pop("drives", None)
    try:
        return generate_drives(out_dir=out_dir, drives=drives, **args)
    except OffroadError as exc:
        raise fail(str(exc), recipe_path) from None
