"""Provenance of a run: git commit and dirty flag, package versions, platform, hardware, manifest hashes.

Written once per run to ``<run>/provenance.json`` so that a number in a report can be traced to the
code and data that produced it.
"""
from __future__ import annotations

import os
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable

from ..gitinfo import git_state

__all__ = ["PACKAGES", "package_versions", "manifest_hashes", "hardware", "collect"]

# distribution names whose versions every run records
PACKAGES = ("torch", "kornia", "numpy", "scipy", "scikit-learn", "scikit-image", "open3d-cpu", "open3d",
            "matplotlib", "papermill", "nbconvert", "pydantic")


def package_versions(names: Iterable[str] = PACKAGES) -> dict[str, str]:
    """Installed versions of ``names`` (absent distributions are left out).

    Examples:
        >>> "numpy" in package_versions(["numpy"])
        True
    """
    out = {}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            continue
    return out


def manifest_hashes(paths: Iterable[str | Path]) -> dict[str, str]:
    """``{manifest path: Manifest.data_hash()}`` (hash of the manifest and every file it names)."""
    from ..data.manifest import load_manifest

    return {str(p): load_manifest(p).data_hash() for p in paths}


def hardware() -> dict[str, Any]:
    """``{"cpu", "cores", "torch_threads", "gpu"}``: the CPU model, the cores this process may use, torch's
    intra-op threads, and the CUDA device name (None without one)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((l.split(":", 1)[1].strip() for l in f if l.startswith("model name")), cpu)
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        import torch

        threads = torch.get_num_threads()
        gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except Exception:  # torch missing or a broken CUDA install: record what is known
        threads, gpu = None, None
    return {"cpu": cpu, "cores": cores, "torch_threads": threads, "gpu": gpu}


def collect(repo: str | Path, manifests: Iterable[str | Path] = ()) -> dict[str, Any]:
    """Everything ``provenance.json`` records (see the module docstring)."""
    return {
        "git": git_state(repo),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "hardware": hardware(),
        "packages": package_versions(),
        "manifests": manifest_hashes(manifests),
    }
