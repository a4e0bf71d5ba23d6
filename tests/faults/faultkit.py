"""Fault-suite plumbing: output snapshots, the case recorder, and a tiny valid dataset to break.

A *case* feeds one bad input to one entry point and is classified as

- **refused cleanly**: the library raised one :class:`~offroadlib.errors.OffroadError` (the CLI: exit
  code != 0, a one-line ``error: ...`` on stderr, no ``Traceback``) whose message names the file
  and the field, and no file under the watched folders was created, removed or changed (names,
  sizes, mtimes and SHA-256 compared; empty folders are not files and are tolerated);
- **crashed**: anything else (another exception, a traceback, exit 0 on bad input, a vague message,
  an output touched).

The ``fault`` fixture (``conftest.py``) records every case; ``pytest_terminal_summary`` prints
``faults: N tried, N refused cleanly, N crashed``.
"""
from __future__ import annotations

import hashlib
import io
import os
import subprocess
import sys
import traceback
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, Sequence

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable

# --------------------------------------------------------------------------------------------------
Snapshot = dict[str, tuple[int, int, str]]


def snapshot(*roots: str | Path) -> Snapshot:
    """``{path: (size, mtime_ns, sha256)}`` of every file (and symlink) under ``roots``."""
    out: Snapshot = {}
    for r in roots:
        r = Path(r)
        if r.is_file() or r.is_symlink():
            files = [r]
        elif r.is_dir():
            files = [p for p in r.rglob("*") if p.is_file() or p.is_symlink()]
        else:
            files = []
        for p in files:
            if p.is_symlink() and not p.exists():
                out[str(p)] = (-1, 0, "dangling-link")
                continue
            st = p.lstat() if p.is_symlink() else p.stat()
            out[str(p)] = (st.st_size, st.st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest()
                           if p.is_file() else "")
    return out


def diff_snapshots(before: Snapshot, after: Snapshot) -> list[str]:
    """Human-readable list of created / removed / changed files."""
    out = [f"created {k}" for k in sorted(set(after) - set(before))]
    out += [f"removed {k}" for k in sorted(set(before) - set(after))]
    out += [f"changed {k}" for k in sorted(set(before) & set(after)) if before[k] != after[k]]
    return out


# --------------------------------------------------------------------------------------------------
@dataclass
class Case:
    test: str
    name: str
    refused: bool
    reason: str = ""
    known_bug: bool = False


@dataclass
class Recorder:
    """Collects cases for the summary line."""

    cases: list[Case] = field(default_factory=list)

    def counts(self) -> tuple[int, int, int, int]:
        n = len(self.cases)
        ok = sum(c.refused for c in self.cases)
        known = sum((not c.refused) and c.known_bug for c in self.cases)
        return n, ok, n - ok, known


RECORDER = Recorder()


def _names_in(msg: str, names: Sequence[str]) -> list[str]:
    return [n for n in names if str(n) not in msg]


class Fault:
    """Per-test handle (the ``fault`` fixture): run a case, classify it, record it, fail on a crash."""

    def __init__(self, nodeid: str, known_bug: bool, capsys: Any = None):
        self.nodeid = nodeid
        self.known_bug = known_bug
        self.capsys = capsys
        self.n = 0

    def _record(self, name: Optional[str], refused: bool, reason: str = "") -> None:
        self.n += 1
        RECORDER.cases.append(Case(self.nodeid, name or f"case{self.n}", refused, reason, self.known_bug))
        if not refused:
            pytest.fail(f"crashed: {reason}", pytrace=False)

    # --- library calls -------------------------------------------------------------------------
    def refuses(self, fn: Callable[[], Any], names: Sequence[str] = (), watch: Iterable[str | Path] = (),
                name: Optional[str] = None) -> str:
        """Run ``fn``; it must raise one OffroadError naming ``names`` and touch nothing under ``watch``.

        Returns the error message.
        """
        from offroadlib.errors import OffroadError

        watch = list(watch)
        before = snapshot(*watch)
        msg, reason = None, ""
        try:
            fn()
            reason = "accepted the bad input (no error)"
        except OffroadError as exc:
            msg = str(exc)
        except Exception as exc:  # noqa: BLE001 - any other exception is a crash
            tb = traceback.format_exc(limit=-3)
            reason = f"{type(exc).__name__}: {str(exc)[:300]}\n{tb}"
        touched = diff_snapshots(before, snapshot(*watch))
        if msg is not None:
            missing = _names_in(msg, names)
            if "\n" in msg.strip():
                reason = f"multi-line message: {msg!r}"
            elif missing:
                reason = f"message does not name {missing}: {msg!r}"
        if touched:
            reason = (reason + "; " if reason else "") + "output touched: " + ", ".join(touched[:5])
        self._record(name, not reason, reason)
        return msg or ""

    # --- CLI -----------------------------------------------------------------------------------
    def cli_refuses(self, argv: Sequence[str], names: Sequence[str] = (), watch: Iterable[str | Path] = (),
                    name: Optional[str] = None) -> str:
        """``offroadlib.cli.main(argv)`` in process: exit != 0, one ``error:`` line naming ``names``,
        no traceback, nothing under ``watch`` touched. Returns stderr."""
        from offroadlib.cli import main

        watch = list(watch)
        before = snapshot(*watch)
        out, err = io.StringIO(), io.StringIO()
        rc, reason = None, ""
        try:
            with redirect_stdout(out), redirect_stderr(err):
                rc = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse usage errors exit 2 after printing 'error: ...'
            rc = exc.code if isinstance(exc.code, int) else 1
        except BaseException as exc:  # noqa: BLE001
            reason = f"exception escaped the CLI: {type(exc).__name__}: {str(exc)[:300]}\n" + traceback.format_exc(limit=-3)
        if self.capsys is not None:  # tqdm / warnings written straight to sys.stderr
            c = self.capsys.readouterr()
            out.write(c.out)
            err.write(c.err)
        reason = reason or self._judge_cli(rc, out.getvalue(), err.getvalue(), names)
        touched = diff_snapshots(before, snapshot(*watch))
        if touched:
            reason = (reason + "; " if reason else "") + "output touched: " + ", ".join(touched[:5])
        self._record(name, not reason, reason)
        return err.getvalue()

    def subprocess_refuses(self, argv: Sequence[str], names: Sequence[str] = (), watch: Iterable[str | Path] = (),
                           name: Optional[str] = None, timeout: float = 120) -> str:
        """As :meth:`cli_refuses`, in a real ``python -m offroadlib`` subprocess."""
        watch = list(watch)
        before = snapshot(*watch)
        p = subprocess.run([PY, "-m", "offroadlib", *map(str, argv)], capture_output=True, text=True,
                           cwd=REPO, timeout=timeout, env=dict(os.environ, PYTHONWARNINGS="ignore"))
        reason = self._judge_cli(p.returncode, p.stdout, p.stderr, names)
        touched = diff_snapshots(before, snapshot(*watch))
        if touched:
            reason = (reason + "; " if reason else "") + "output touched: " + ", ".join(touched[:5])
        self._record(name, not reason, reason)
        return p.stderr

    @staticmethod
    def _judge_cli(rc: Optional[int], out: str, err: str, names: Sequence[str]) -> str:
        if rc == 0:
            return f"exit 0 on bad input (stdout: {out[-200:]!r})"
        if "Traceback" in err or "Traceback" in out:
            return f"traceback printed: {err[-600:]!r}"
        lines = [ln for ln in err.splitlines() if "error:" in ln]
        if len(lines) != 1:
            return f"expected one 'error:' line on stderr, got {len(lines)}: {err[-400:]!r}"
        missing = _names_in(lines[0], names)
        if missing:
            return f"error line does not name {missing}: {lines[0]!r}"
        return ""


# --------------------------------------------------------------------------------------------------
W, H = 16, 12


def _png(path: Path, arr: np.ndarray) -> None:
    from offroadlib.io import write_png

    write_png(path, arr)


def make_dataset(root: Path, n_frames: int = 2) -> Path:
    """A tiny valid dataset: 16x12 images, masks, LiDAR (.bin + .label), poses, anchors; returns the manifest."""
    rng = np.random.default_rng(0)
    root.mkdir(parents=True, exist_ok=True)
    frames = []
    for i in range(n_frames):
        fid = f"{i:06d}"
        _png(root / "images" / f"{fid}.png", rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        mask = np.zeros((H, W), np.uint8)
        mask[:, W // 2:] = 1
        _png(root / "masks" / f"{fid}.png", mask)
        (root / "lidar").mkdir(exist_ok=True)
        rng.standard_normal((10, 4)).astype(np.float32).tofile(root / "lidar" / f"{fid}.bin")
        np.arange(10, dtype=np.uint32).tofile(root / "lidar" / f"{fid}.label")
        frames.append({
            "id": fid, "image": f"images/{fid}.png", "timestamp": float(i), "sequence": "s0",
            "split": "train" if i % 2 == 0 else "test",
            "pose": {"position": [float(i), 0.0, 0.0], "quaternion": [1.0, 0.0, 0.0, 0.0]},
            "lidar": f"lidar/{fid}.bin", "lidar_labels": f"lidar/{fid}.label", "mask": f"masks/{fid}.png",
            "anchors": [{"box": [0, 0, 4, 4], "label": 0}, {"box": [10, 6, 4, 4], "label": 1}],
        })
    doc = {
        "version": 1, "dataset": "faults", "calibration": {
            "image_size": [W, H], "K": [[10.0, 0.0, 8.0], [0.0, 10.0, 6.0], [0.0, 0.0, 1.0]],
            "camera_from_vehicle": [[0, -1, 0, 0], [0, 0, -1, 1.5], [1, 0, 0, 0], [0, 0, 0, 1]],
            "lidar_from_vehicle": np.eye(4).tolist()},
        "classes": [{"id": 0, "name": "road", "color": [128, 128, 128]}, {"id": 1, "name": "grass", "color": [0, 200, 0]}],
        "ignore_ids": [255], "frames": frames,
    }
    path = root / "manifest.yaml"
    write_doc(path, doc)
    return path


def read_doc(path: Path) -> dict:
    return yaml.safe_load(Path(path).read_text())


def write_doc(path: Path, doc: Any) -> Path:
    Path(path).write_text(yaml.safe_dump(doc, sort_keys=False))
    return Path(path)
