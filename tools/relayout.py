#!/usr/bin/env python3
"""Codemod: move offroadlib's flat modules into stage packages, in the order the notebooks walk.

    python tools/relayout.py --check     # print the moves, fail on a module the table does not know
    python tools/relayout.py             # apply: git mv, rewrite imports and references, docstrings

Stages (a later stage imports earlier ones, never the reverse; ``tests/test_stage_order.py`` checks
it once the layout exists): the core helpers stay at the top (errors, checks, io, device, config,
overrides, gitinfo, schedule, colors, plots, cli), then ``data/``, ``method/``, ``inference/``,
``evaluation/``, ``mapping/``, ``benches/``, ``study/``, ``commands/``.

What it does, on a clean git work tree at the repository root:

1. Reads every module of ``offroadlib/``; each top-level module or package must be in :data:`MOVES`
   (it moves) or :data:`KEEP` (it stays). Anything else stops the run, naming the module and the
   table to add it to (so a module added after this table was written is never left behind).
2. Rewrites every dotted reference ``offroadlib.<old>`` and path ``offroadlib/<old>`` in the tracked
   text files (library, tests, notebook sources, docs, README, Makefile, configs), then the relative
   imports of every module for its new place (``ast`` finds them, deferred ones included) and
   ``from offroadlib import <moved module>`` (in that order: the new ``offroadlib.mapping`` package
   has the old ``mapping`` module's name, so no rewrite may run over another's output).
4. ``git mv``-s the files, writes each new stage package's ``__init__.py`` docstring, and writes
   the notebooks again from their sources (``python -m offroadlib.study.pairing``).

It refuses to run twice (``offroadlib/method/`` exists) and touches nothing on ``--check``.
"""
from __future__ import annotations

import argparse
import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = "offroadlib"

# old top-level module or package (relative to offroadlib) -> new dotted place
MOVES: dict[str, str] = {
    # data: what the method reads
    "manifest": "data.manifest", "transforms": "data.transforms", "annotate": "data.annotate",
    "adapters": "data.adapters", "synth": "data.synth", "splits": "data.splits",
    # method: the contrastive encoder and its training (paper III-B), clustering
    "patches": "method.patches", "sampling": "method.sampling", "augment": "method.augment",
    "encoder": "method.encoder", "losses": "method.losses", "train": "method.train",
    "checkpoint": "method.checkpoint", "variants": "method.variants", "embed": "method.embed",
    "cluster": "method.cluster", "pretrain": "method.pretrain", "recipe": "method.recipe",
    # inference: segmenting frames (exact sliding window, the dense student), run folders as segmenters
    "segment": "inference.segment", "dense": "inference.dense", "dense_encoder": "inference.dense_encoder",
    "distill": "inference.distill", "run_model": "inference.run_model", "segment_drive": "inference.segment_drive",
    "preview": "inference.preview", "refine": "inference.refine",
    # evaluation: scores and baselines
    "metrics": "evaluation.metrics", "evaluate": "evaluation.evaluate", "baselines": "evaluation.baselines",
    "pixel_eval": "evaluation.pixel_eval", "intervals": "evaluation.intervals",
    # mapping: cameras, LiDAR, BEV maps
    "geometry": "mapping.geometry", "lidar": "mapping.lidar", "mapping": "mapping.bev",
    "grid_layers": "mapping.grid_layers", "drive_map": "mapping.drive_map", "map_scores": "mapping.scores",
    # benches: timings of the whole pipeline
    "bench": "benches.suite", "bev_bench": "benches.bev", "bench_drive": "benches.drive",
}
# modules and packages that stay where they are (core helpers, the study, the commands)
KEEP = {"__init__", "__main__", "cli", "errors", "checks", "io", "device", "config", "overrides", "gitinfo",
        "schedule", "colors", "plots", "study", "commands"}
STAGE_DOCS = {
    "data": "Data: manifests and their readers, dataset adapters, the synthetic world, the simulated\n"
            "annotator, rigid transforms. Everything later stages read; imports only the core helpers.",
    "method": "The method (paper III-B): patches, sampling, augmentation, the encoder, InfoNCE, training,\n"
              "checkpoints, the paper's variants, anchor embedding, K-means centres. Imports data and core.",
    "inference": "Inference: segmenting frames with a trained encoder (the exact sliding window, the distilled\n"
                 "dense student) and run folders as segmenters. Imports method, data and core.",
    "evaluation": "Evaluation: anchor accuracy, ARI / NMI, Hungarian mIoU, the evaluation API, the baselines.\n"
                  "Imports inference, method, data and core.",
    "mapping": "Mapping: camera and LiDAR geometry, label transfer to points, BEV semantic maps and their\n"
               "files. Imports evaluation and earlier stages.",
    "benches": "Benchmarks of the pipeline's speed and agreement (the ``bench`` command prints them).\n"
               "Imports every stage before it.",
}
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".yaml", ".yml", ".cfg", ".ini", ".css", ".html", ".json"}
SKIP_DIRS = ("tests/fixtures/", "tools/", "tests/test_relayout.py", "tests/test_stage_order.py")


class RelayoutError(SystemExit):
    pass


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / PKG).rglob("*.py"))}


def remap(name: str) -> str:
    """An absolute dotted name of the old layout in the new one (``offroadlib.mapping.X`` ->
    ``offroadlib.mapping.bev.X``); names outside the moved modules are returned unchanged."""
    parts = name.split(".")
    if len(parts) < 2 or parts[0] != PKG or parts[1] not in MOVES:
        return name
    return ".".join([PKG, *MOVES[parts[1]].split("."), *parts[2:]])


def check_table(mods: dict[str, Path]) -> list[str]:
    """Every top-level module / package of offroadlib is in MOVES or KEEP; returns the unmapped."""
    tops = sorted({m.split(".")[1] if m != PKG else "__init__" for m in mods})
    return [t for t in tops if t not in MOVES and t not in KEEP]


def _package_of(mod: str, path: Path) -> list[str]:
    return mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]


def _relative(from_pkg: list[str], target: str) -> str:
    t = target.split(".")
    common = 0
    while common < min(len(from_pkg), len(t)) and from_pkg[common] == t[common]:
        common += 1
    return "." * (len(from_pkg) - common + 1) + ".".join(t[common:])


def rewrite_imports(src: str, old_mod: str, old_path: Path, known: set[str]) -> str:
    """Rewrite the relative imports (and ``from offroadlib import m``) of one module for its new place.
    Outside the package (``old_mod`` not ``offroadlib...``: tests, notebooks, docs) only the absolute
    ``from offroadlib import m`` forms change (other dotted names are :func:`rewrite_text`'s)."""
    inside = old_mod.split(".")[0] == PKG
    new_mod = remap(old_mod)
    old_pkg = _package_of(old_mod, old_path)
    new_pkg = _package_of(new_mod, old_path)  # __init__ stays __init__
    lines = src.split("\n")
    edits: dict[int, str] = {}
    for node in ast.walk(ast.parse(src)):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level and not inside:
            continue
        if node.level:
            base = old_pkg[:len(old_pkg) - node.level + 1]
            base_abs = ".".join(base + ([node.module] if node.module else []))
        elif node.module == PKG:
            base_abs = PKG
        else:
            continue
        groups: dict[str, list[str]] = {}
        for a in node.names:
            sub = f"{base_abs}.{a.name}"
            if node.module is None or node.module == PKG:
                if sub in known:  # `from . import module`: the module may move on its own
                    parent, leaf = remap(sub).rsplit(".", 1)
                    alias = a.asname or (a.name if leaf != a.name else None)  # a renamed module keeps its old name
                    groups.setdefault(parent, []).append(leaf + (f" as {alias}" if alias else ""))
                    continue
            groups.setdefault(remap(base_abs), []).append(a.name + (f" as {a.asname}" if a.asname else ""))
        line = lines[node.lineno - 1]
        m = re.match(r"^(\s*)from\s+(\S+)\s+import\s+(.*)$", line)
        if m is None:
            raise RelayoutError(f"{old_path}:{node.lineno}: cannot read this import statement")
        indent = m.group(1)
        spell = (lambda tgt: _relative(new_pkg, tgt)) if node.level else (lambda tgt: tgt)
        if len(groups) == 1:
            (tgt, names), = groups.items()
            if node.module is None or node.module == PKG:
                if node.end_lineno != node.lineno:
                    raise RelayoutError(f"{old_path}:{node.lineno}: multi-line 'from . import' of modules")
                tail = m.group(3)
                comment = tail[tail.index("#"):] if "#" in tail else ""
                edits[node.lineno - 1] = f"{indent}from {spell(tgt)} import {', '.join(names)}" + \
                    (f"  {comment}" if comment else "")
            else:
                edits[node.lineno - 1] = f"{indent}from {spell(tgt)} import {m.group(3)}"
        else:
            if node.end_lineno != node.lineno:
                raise RelayoutError(f"{old_path}:{node.lineno}: a multi-line import of modules bound for several packages")
            edits[node.lineno - 1] = "\n".join(f"{indent}from {spell(t)} import {', '.join(n)}" for t, n in groups.items())
    for i, text in edits.items():
        lines[i] = text
    return "\n".join(lines)


def _text_pattern() -> re.Pattern:
    names = sorted(MOVES, key=len, reverse=True)
    return re.compile(r"\b" + PKG + r"\.(" + "|".join(map(re.escape, names)) + r")\b")


def _path_pattern() -> re.Pattern:
    names = sorted(MOVES, key=len, reverse=True)
    return re.compile(r"\b" + PKG + r"/(" + "|".join(map(re.escape, names)) + r")(\.py\b|/)")


def rewrite_text(text: str) -> str:
    """Dotted references and paths of moved modules in any text (code, docs, configs)."""
    text = _text_pattern().sub(lambda m: remap(f"{PKG}.{m.group(1)}"), text)

    def path(m: re.Match) -> str:
        new = MOVES[m.group(1)].replace(".", "/")
        return f"{PKG}/{new}{m.group(2)}"
    return _path_pattern().sub(path, text)


def plan() -> tuple[dict[str, Path], list[tuple[Path, Path]]]:
    mods = modules()
    unmapped = check_table(mods)
    if unmapped:
        raise RelayoutError("unmapped module(s) in offroadlib/: " + ", ".join(unmapped) +
                            " -- add each to MOVES (with its stage) or KEEP in tools/relayout.py")
    moves = []
    for old, new in MOVES.items():
        src = ROOT / PKG / old
        src = src if src.is_dir() else src.with_suffix(".py")
        if not src.exists():
            raise RelayoutError(f"MOVES names {PKG}/{old}, which does not exist")
        dst = ROOT / PKG / Path(*new.split("."))
        moves.append((src, dst if src.is_dir() else dst.with_suffix(".py")))
    return mods, moves


def apply(check: bool) -> None:
    if (ROOT / PKG / "method").is_dir():
        raise RelayoutError("the stage layout is already there (offroadlib/method/): nothing to do")
    mods, moves = plan()
    for src, dst in moves:
        print(f"{src.relative_to(ROOT)} -> {dst.relative_to(ROOT)}")
    if check:
        return
    if git("status", "--porcelain", "--untracked-files=no").strip():
        raise RelayoutError("the work tree has uncommitted changes: commit or stash them first")
    known = set(mods)
    by_path = {path: mod for mod, path in mods.items()}
    new_text: dict[Path, str] = {}
    for rel in git("ls-files").splitlines():  # every tracked text file: references first, then imports
        p = ROOT / rel
        if p.suffix not in TEXT_SUFFIXES and p.name != "Makefile" or rel.startswith(SKIP_DIRS) or not p.is_file():
            continue
        text = rewrite_text(p.read_text(encoding="utf-8"))  # dotted names `offroadlib.<old>` and paths
        if p.suffix == ".py":  # relative imports (package modules) and `from offroadlib import <module>`
            text = rewrite_imports(text, by_path.get(p, "outside"), p, known)
        if text != p.read_text(encoding="utf-8"):
            new_text[p] = text
    for p, text in new_text.items():
        if text != p.read_text(encoding="utf-8"):
            p.write_text(text, encoding="utf-8")
    for stage, doc in STAGE_DOCS.items():
        init = ROOT / PKG / stage / "__init__.py"
        init.parent.mkdir(parents=True, exist_ok=True)
        init.write_text(f'"""{doc}\n"""\n', encoding="utf-8")
        git("add", str(init.relative_to(ROOT)))
    for src, dst in moves:
        dst.parent.mkdir(parents=True, exist_ok=True)
        git("mv", str(src.relative_to(ROOT)), str(dst.relative_to(ROOT)))
    env = {"PYTHONPATH": str(ROOT)}
    import os

    subprocess.run([sys.executable, "-m", f"{PKG}.study.pairing"], cwd=ROOT, check=True,
                   env={**os.environ, **env}, stdout=subprocess.DEVNULL)
    git("add", "-A", PKG, "tests", "notebooks", "docs")
    print(f"moved {len(moves)} modules / packages; review `git diff --cached --stat`, run `make test`, commit")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="print the moves and check the table; change nothing")
    args = ap.parse_args(argv)
    try:
        apply(args.check)
    except RelayoutError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
