"""Run the numbered notebooks of the study with papermill, in order, into one run folder (the profile,
overrides and notebook parameters it reads: :mod:`offroadlib.study.plan`).

A profile (``offroadlib/profiles/<name>.yaml``) holds ``data`` (how to generate the synthetic
subsets) and ``parameters`` (plain values handed to the notebooks). Each notebook receives the
parameters its ``parameters`` cell declares, plus ``run_dir`` and ``manifests``. ``--set key=value``
overrides a parameter (value parsed as a YAML scalar); an unknown key is an error.

Resume: every notebook gets a key = SHA-256 of its source, the parameters it receives, the data
hashes of the manifests, the hash of the library's sources, and the key of the notebook before it (so a change reruns that notebook
and every later one). ``state.json`` records the key of each notebook that finished.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, Sequence

from ..errors import fail
from ..io import read_yaml, write_yaml, write_json
from ..data.manifest import load_manifest
from . import needs, provenance
from .plan import DEFAULT_NOTEBOOKS, PROFILES, REPO_ROOT, discover_notebooks, load_profile, notebook_parameters
from .rundir import RunDir

__all__ = ["rebuild_report", "NOTEBOOKS", "EXPECTED_METRICS", "resume_keys", "prepare_data", "check_metrics", "run_study"]

NOTEBOOKS = ("01_annotations", "02_training", "03_clustering", "04_segmentation", "05_lidar_analysis",
             "06_mapping", "07_cross_scene", "08_real_data")
# keys every notebook must write to metrics/<nb>.json (all finite numbers); checked by tests/test_study.py
EXPECTED_METRICS: dict[str, tuple[str, ...]] = {
    "01_annotations": ("n_frames", "n_train_frames", "n_test_frames", "n_anchors", "anchors_per_frame"),
    "02_training": ("final_loss", "first_loss", "steps", "train_seconds", "query_pos_sim", "query_neg_sim"),
    "03_clustering": ("K", "anchor_accuracy_train", "anchor_accuracy_test", "anchor_accuracy_other"),
    "04_segmentation": ("miou", "pixel_accuracy", "ari", "nmi", "miou_random_init", "miou_handcrafted"),
    "05_lidar_analysis": ("n_points_labelled", "height_mean_spread"),
    "06_mapping": ("map_accuracy_flat", "map_accuracy_lidar", "conf_right_lidar", "conf_wrong_lidar"),
    "07_cross_scene": ("mean_other_base", "mean_other_BG256", "mean_other_handcrafted"),
    "08_real_data": ("available",),
}


def _select(paths: list[Path], only: Optional[Sequence[str]]) -> set[str]:
    names = [p.stem for p in paths]
    if not only:
        return set(names)
    chosen = set()
    for o in only:
        hits = [n for n in names if n == o or n.startswith(o.removesuffix(".ipynb"))]
        if not hits:
            raise fail(f"--only: no notebook '{o}' (have: {', '.join(names)})")
        chosen.update(hits)
    return chosen


def code_hash() -> str:
    """SHA-256 over the library's Python sources (a library change invalidates resumed notebooks)."""
    h = hashlib.sha256()
    pkg = Path(__file__).resolve().parents[1]
    for p in sorted(pkg.rglob("*.py")):
        h.update(p.relative_to(pkg).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def resume_keys(paths: list[Path], params: dict[str, dict[str, Any]], data_hashes: dict[str, str],
                code: str = "") -> dict[str, str]:
    """Resume key per notebook: hash of its bytes, its parameters, the data hashes, the library code
    hash and the previous notebook's key."""
    keys, prev = {}, code
    data = json.dumps(sorted(data_hashes.values()))
    for p in paths:
        h = hashlib.sha256(p.read_bytes())
        h.update(json.dumps({k: v for k, v in params[p.stem].items() if k != "run_dir"}, sort_keys=True,
                            default=str).encode())
        h.update(data.encode())
        h.update(prev.encode())
        keys[p.stem] = prev = h.hexdigest()
    return keys


# --- data ----------------------------------------------------------------------------------------
def prepare_data(data_cfg: dict[str, Any], data_dir: str | Path, log: Callable[[str], None] = print) -> list[Path]:
    """Generate the synthetic subsets the profile names into ``data_dir/<subset>/`` (when absent).

    ``data_cfg``: ``{"seed", "width", "height", "subsets": {"A": frames, ...}, "train_frames": {"A": n},
    "test_frames": {"A": n}, "drives": {"val": {"seed", "frames"}, "test": {...}}}`` (frames carrying
    training / same-drive evaluation anchors, default 10 % each; validation and test drives through
    other worlds, see :func:`offroadlib.data.synth.generate_drives`). A subset folder that
    was generated with other settings (recorded in ``study_generation.json``) is regenerated; a
    manifest without that record (the user's own data) is used as it is.

    Returns:
        The manifest paths, in the order of ``subsets``.
    """
    from ..io import read_json

    if data_cfg.get("source") == "real":
        from .real_data import prepare_profile_data

        return prepare_profile_data(data_cfg, data_dir, log)
    data_dir = Path(data_dir)
    out = []
    for subset, frames in (data_cfg.get("subsets") or {}).items():
        folder = data_dir / subset
        manifest = folder / "manifest.yaml"
        record = folder / "study_generation.json"
        n_train = int((data_cfg.get("train_frames") or {}).get(subset, max(1, round(0.1 * int(frames)))))
        n_test = int((data_cfg.get("test_frames") or {}).get(subset, max(1, round(0.1 * int(frames)))))
        want = {"subset": subset, "frames": int(frames), "seed": int(data_cfg.get("seed", 0)),
                "width": int(data_cfg.get("width", 640)), "height": int(data_cfg.get("height", 360)),
                "train_frames": n_train, "test_frames": n_test}
        if data_cfg.get("drives"):  # validation / test drives in other worlds (synth.generate_drives)
            want["drives"] = {k: dict(v) for k, v in data_cfg["drives"].items()}
        if n_train + n_test > want["frames"]:
            raise fail(f"data: subset {subset} has {frames} frames, fewer than {n_train} train + {n_test} test")
        if manifest.is_file() and (not record.is_file() or read_json(record) == want):
            log(f"data {subset}: using {manifest}")
        else:
            from ..data.synth import generate_drives

            t0 = time.perf_counter()
            log(f"data {subset}: generating {frames} frames at {want['width']}x{want['height']} ...")
            manifest = Path(generate_drives(subset, want["frames"], want["seed"], folder, want.get("drives"),
                                            width=want["width"], height=want["height"],
                                            annotated_fraction=n_train / want["frames"],
                                            test_fraction=n_test / want["frames"], progress=False))
            write_json(record, want)
            log(f"data {subset}: done in {time.perf_counter() - t0:.1f} s -> {manifest}")
        out.append(manifest)
    return out


def check_metrics(merged: dict[str, Any], names: Iterable[str]) -> list[str]:
    """Expected keys that are missing or not finite numbers, as ``"nb: key"`` strings."""
    bad = []
    for n in names:
        got = merged.get(n, {})
        for k in EXPECTED_METRICS.get(n, ()):
            v = got.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad.append(f"{n}: {k}")
    return bad


# --- the run -------------------------------------------------------------------------------------
def run_study(profile: dict[str, Any], out: str | Path, data_dir: str | Path = "data",
              manifests: Sequence[str | Path] = (), resume: bool = False, only: Optional[Sequence[str]] = None,
              notebooks_dir: str | Path = DEFAULT_NOTEBOOKS, report: bool = True,
              log: Callable[[str], None] = print, code_key: Optional[str] = None) -> int:
    """Run the study; return 0 when every selected notebook finished, 1 when one failed.

    Args:
        profile: a profile from :func:`load_profile` (overrides already applied).
        out: the run folder.
        data_dir: where the synthetic subsets live or are generated (ignored with ``manifests``).
        manifests: the user's own manifests (instead of the synthetic subsets).
        resume: skip notebooks whose resume key matches ``state.json``.
        only: run only these notebooks (names or prefixes like ``"04"``).
        notebooks_dir: the folder of numbered notebooks.
        report: write ``report.html`` at the end.
        code_key: the library part of the resume key (default :func:`code_hash`; tests pin it).
    """
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    run = RunDir(Path(out).resolve())
    run.root.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    mpaths = [Path(m).resolve() for m in manifests] or [m.resolve() for m in prepare_data(profile["data"], data_dir, log)]
    if manifests:  # the user's own data: the split every notebook will use, or one sentence why none can be made
        from .pipeline import load_manifests

        load_manifests(mpaths, log=log)
    data_seconds = time.perf_counter() - t_start
    paths = discover_notebooks(notebooks_dir)
    selected = _select(paths, only)
    base = dict(profile["parameters"], run_dir=str(run.root), manifests=[str(m) for m in mpaths])
    for k, v in base.items():  # folders other than the run folder: relative to where the study is started
        if k.endswith("_dir") and k != "run_dir" and isinstance(v, str) and v and not Path(v).is_absolute():
            base[k] = str(Path(v).resolve())
    params = {}
    for p in paths:
        declared = notebook_parameters(p)
        params[p.stem] = {k: v for k, v in base.items() if k in declared}
    hashes = provenance.manifest_hashes(mpaths)
    write_yaml(run.config, {"profile": profile.get("name"), "data": profile.get("data"),
                            "seeds": {"parameters": base.get("seed"), "data": profile.get("data", {}).get("seed")},
                            "parameters": base, "notebooks": [p.stem for p in paths]})
    write_json(run.provenance, dict(provenance.collect(REPO_ROOT, []), manifests=hashes))
    keys = resume_keys(paths, params, hashes, code_hash() if code_key is None else code_key)
    state = run.read_state()
    names = [p.stem for p in paths]
    rc = 0
    first = load_manifest(mpaths[0]) if mpaths else None  # the training drive: what the data allows
    log(f"study '{profile.get('name')}' -> {run.root} ({len(selected)} of {len(paths)} notebooks)")
    for i, p in enumerate(paths, 1):
        name = p.stem
        tag = f"[{i}/{len(paths)}] {name}"
        if name not in selected:
            continue
        reason = needs.skip_reason(name, first) if first is not None else None
        if reason is not None:  # e.g. notebook 05 on a camera-only drive: said once, never a traceback
            log(f"{tag}: skipped: {reason}")
            run.metrics_file(name).unlink(missing_ok=True)
            state[name] = {"key": keys[name], "status": "skipped", "error": reason}
            run.write_state(state)
            continue
        prev = state.get(name, {})
        if resume and prev.get("key") == keys[name] and prev.get("status") == "ok" and run.notebook(name).is_file():
            log(f"{tag}: unchanged, skipped")
            continue
        log(f"{tag}: running ...")
        run.notebook(name).parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        state[name] = {"key": keys[name], "status": "running"}
        run.write_state(state)
        run.metrics_file(name).unlink(missing_ok=True)  # never merge a previous run's numbers
        # papermill rewrites its output after every cell: run into a hidden file and rename it into place
        # afterwards, so a kill mid-notebook never leaves a half-run notebook where a good one was
        partial = run.notebook(name).with_name(f".{name}.running.ipynb")
        try:
            pm.execute_notebook(str(p), str(partial), parameters=params[name], kernel_name="python3",
                                cwd=str(run.root), progress_bar=False, log_output=False)
            error = None
        except PapermillExecutionError as exc:
            error = f"cell {exc.exec_count}: {exc.ename}: {exc.evalue}"
        except Exception as exc:  # a dead kernel, a missing kernel spec, an unreadable notebook
            error = f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}"
        if partial.is_file():  # kept on failure too: the executed notebook shows the failing cell
            os.replace(partial, run.notebook(name))
        elapsed = time.perf_counter() - t0
        if error is None and not run.metrics_file(name).is_file():
            error = f"the notebook wrote no {run.metrics_file(name).relative_to(run.root)}"
        state[name] = {"key": keys[name], "status": "ok" if error is None else "failed",
                       "seconds": round(elapsed, 2)}
        if error is not None:
            state[name]["error"] = error
        run.write_state(state)
        if error is not None:
            log(f"{tag}: FAILED after {elapsed:.1f} s\n  {error}")
            for later in [q.stem for q in paths[i:]]:  # outputs of later notebooks no longer follow
                if later in state:
                    state[later]["status"] = "stale"
            run.write_state(state)
            rc = 1
            break
        log(f"{tag}: ok ({elapsed:.1f} s)")
    merged = run.merge_metrics([n for n in names if state.get(n, {}).get("status") == "ok"])
    missing = check_metrics(merged, [n for n in names if state.get(n, {}).get("status") == "ok"])
    if missing:
        log("warning: missing or non-finite metrics: " + ", ".join(missing))
    total = time.perf_counter() - t_start
    if report:
        from .report import build_report

        build_report(run, names, profile, timings={"data_seconds": data_seconds, "total_seconds": total})
        log(f"report: {run.report} ({run.report.stat().st_size / 1e6:.2f} MB)")
    log(f"{'done' if rc == 0 else 'stopped'} in {total:.1f} s (data {data_seconds:.1f} s)")
    return rc


def rebuild_report(out: str | Path) -> Path:
    """Build ``report.html`` again from an existing run folder (its config, state, metrics and notebooks).

    Raises:
        OffroadError: ``out`` is not a run folder (no ``config.yaml``).
    """
    from .report import build_report

    run = RunDir(Path(out).resolve())
    if not run.config.is_file():
        raise fail("not a run folder (no config.yaml): run the study into it first", run.root)
    config = read_yaml(run.config) or {}
    name = str(config.get("profile") or run.root.name)
    profile = load_profile(name) if name in PROFILES else {"name": name}
    names = [str(n) for n in config.get("notebooks") or []] or sorted(p.stem for p in (run.root / "notebooks").glob("[0-9]*.ipynb"))
    if not run.metrics.is_file():  # a run stopped before its end: merge what finished
        state = run.read_state()
        run.merge_metrics([n for n in names if state.get(n, {}).get("status") == "ok"])
    return build_report(run, names, profile)
