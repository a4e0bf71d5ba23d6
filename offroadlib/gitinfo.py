"""The git commit (and dirty flag) of the code that ran, for checkpoints, model files and run provenance."""
from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any, Optional

__all__ = ["git_commit", "git_state"]

PACKAGE_DIR = Path(__file__).resolve().parent


def _git(cwd: str | Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True,
                          timeout=30).stdout.strip()


def git_commit(repo: str | Path = PACKAGE_DIR) -> Optional[str]:
    """The HEAD commit of the git work tree at ``repo`` (default: this package's); ``None`` outside a
    git checkout or without git."""
    try:
        return _git(repo, "rev-parse", "HEAD") or None
    except (OSError, subprocess.SubprocessError):
        return None


def git_state(repo: str | Path = PACKAGE_DIR) -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": bool or None}`` of the git work tree at ``repo``.

    ``dirty`` is True when tracked files differ from the commit (untracked files are ignored).
    Both are None when ``repo`` is not inside a git work tree or git is missing.
    """
    try:
        commit = _git(repo, "rev-parse", "HEAD")
        dirty = bool(_git(repo, "status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}
