"""Device selection: CPU by default, CUDA when present and asked for with ``"auto"``.

A CUDA machine with the pinned CPU wheel of torch would silently train on the CPU: ``"auto"`` then
warns once (:func:`gpu_warning`) and says how to install the CUDA build of the same torch version
(``make venv TORCH_INDEX=https://download.pytorch.org/whl/cu126``, README). Importing this module sets up
MKL's vector math on the main thread first (:func:`warm_vml`), so trainings are reproducible on several threads.
"""
from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import os
import platform
import shutil
import warnings
from pathlib import Path
from typing import Iterator

import torch

from .errors import OffroadError

__all__ = ["resolve_device", "gpu_present", "gpu_warning", "configure_streaming", "release_memory", "warm_vml",
           "BF16_SETTINGS", "bf16_supported", "use_bf16"]

_warned = False


def gpu_present() -> bool:
    """Whether this machine shows an NVIDIA GPU (a ``/dev/nvidia<N>`` device or ``nvidia-smi``), whatever torch says."""
    return bool(glob.glob("/dev/nvidia[0-9]*")) or shutil.which("nvidia-smi") is not None


def gpu_warning() -> str | None:
    """A one-line warning when a GPU is present but this torch cannot use it, else None.

    Examples:
        >>> isinstance(gpu_warning(), (str, type(None)))
        True
    """
    if torch.cuda.is_available() or not gpu_present():
        return None
    build = torch.version.cuda or "CPU-only"
    return (f"warning: an NVIDIA GPU is present but torch {torch.__version__} ({build} build) cannot use it; "
            f"training runs on the CPU. Install the CUDA build of the same version: "
            f"make venv TORCH_INDEX=https://download.pytorch.org/whl/cu126 (README, 'GPU')")


def resolve_device(device: str | torch.device | None = "auto") -> torch.device:
    """``"auto"`` -> cuda when available else cpu (warning once when a GPU is present but unusable);
    anything else is passed to ``torch.device``.

    Raises:
        OffroadError: an unknown device string, or CUDA asked for where there is none.

    Examples:
        >>> resolve_device("cpu").type
        'cpu'
    """
    global _warned
    if device is None or device == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        msg = gpu_warning()
        if msg and not _warned:
            _warned = True
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
        return torch.device("cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise OffroadError(f"field 'device': unknown device {device!r} (use auto, cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise OffroadError(f"field 'device': {device!r} asked for, but CUDA is not available here (use auto or cpu)"
                           + (f"; {gpu_warning()}" if gpu_warning() else ""))
    return dev


_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc mallopt parameters (malloc.h)
TRIM_EVERY = 200  # frames between release_memory calls while streaming (segment_drive)


@contextlib.contextmanager
def configure_streaming(threads: int | None = None, workers: int | None = None, exact: bool = False
                        ) -> Iterator[dict]:
    """Process settings for streaming a drive frame by frame (``segment`` and its bench), as a context:
    torch's thread count is restored on exit (the allocator setting stays).

    - Workers and torch threads: the fast path's student is small, so on CPUs frames run side by side,
      one per worker thread, each on ``cores // workers`` torch threads (default ``workers`` = the cores,
      at most 4); the exact path's big batches parallelise well, so ``exact`` gives 1 worker on every core.
      On 2 cores, 2 workers x 1 thread segmented about 1.4x as many frames/s as 1 worker x 2 threads.
    - glibc's allocator: every frame allocates the same few-MB buffers; by default glibc hands blocks over
      128 KiB to ``mmap`` and returns them at ``free``, so every frame page-faults its buffers in afresh.
      A 32 MiB mmap threshold and a 512 MiB trim threshold keep them in the heap (``mallopt``; the same
      as the ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` variables, which win when set). Peak
      memory is the same; freed memory is reused, and :func:`release_memory` (``segment_drive`` calls it
      every ``TRIM_EVERY`` frames) hands the free pages back, else fragmentation creeps RSS up (+10 %
      over 5,000 frames without it, +2 % with it). Skipped on other C libraries.
    - With CUDA, 1 worker (the GPU runs one frame's pass at a time anyway).
    Yields ``{"workers": w, "torch_threads": n, "allocator": description}`` (benches print it).

    Examples:
        >>> before = torch.get_num_threads()
        >>> with configure_streaming(threads=1, workers=3) as s:
        ...     (s["workers"], s["torch_threads"], torch.get_num_threads())
        (3, 1, 1)
        >>> torch.get_num_threads() == before
        True
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    w = int(workers) if workers else (1 if exact or torch.cuda.is_available() else max(1, min(cores, 4)))
    n = int(threads) if threads else max(1, cores // w)
    before = torch.get_num_threads()
    done = "unchanged"
    libc = None if os.environ.get("MALLOC_MMAP_THRESHOLD_") else _glibc()
    if libc is not None and hasattr(libc, "mallopt"):
        if libc.mallopt(_M_MMAP_THRESHOLD, 32 << 20) and libc.mallopt(_M_TRIM_THRESHOLD, 512 << 20):
            done = f"glibc: mmap threshold 32 MiB, trim threshold 512 MiB, trimmed every {TRIM_EVERY} frames"
    torch.set_num_threads(n)
    try:
        yield {"workers": w, "torch_threads": n, "allocator": done}
    finally:
        torch.set_num_threads(before)


@functools.lru_cache(maxsize=None)
def _glibc():
    """The process's glibc (loaded once), or None on other C libraries."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return None
    try:
        return ctypes.CDLL(None)
    except OSError:
        return None


def release_memory() -> bool:
    """Return the allocator's free pages to the system (glibc ``malloc_trim(0)``: every arena, whole free
    pages inside the heap too); a few ms. False where there is no glibc.

    Examples:
        >>> isinstance(release_memory(), bool)
        True
    """
    libc = _glibc()
    return bool(libc is not None and hasattr(libc, "malloc_trim") and libc.malloc_trim(0) >= 0)


# torch's CPU functions that MKL's VML computes (ATen/cpu/vml.h: IMPLEMENT_VML_MKL)
_VML_FUNCTIONS = ("acos", "asin", "atan", "cos", "erf", "erfc", "erfinv", "exp", "log", "log10", "log2", "sin",
                  "sqrt", "tan", "tanh", "trunc")


def warm_vml() -> int:
    """Call each of torch's MKL VML functions once, on this thread alone, before any parallel torch op; returns
    how many were called (float32 and float64 each). Run once at import of this module.

    torch's x86 wheel computes ``sqrt``, ``exp``, ``log`` and more through MKL's VML, one chunk per OpenMP
    thread. When a function's first call in a process came from both OpenMP threads at once (here Adam's
    first ``sqrt`` over a 35k-element tensor), the main thread's chunk was now and then computed to about
    12 bits: off by up to 3e-4 relative instead of 6e-8. That happened in about 1 process in 15, and the same
    seeds then gave another training. MKL's own mode setting does not reach it (torch passes ``VML_HA``
    explicitly). One serial call of each function first (8 elements do not split) lets MKL set it up on one
    thread. Measured: ``docs/experiments/layout_repro.py``; README, Reproducibility.

    Examples:
        >>> warm_vml()
        32
    """
    n = 0
    for dtype in (torch.float32, torch.float64):
        x = torch.full((8,), 0.5, dtype=dtype)
        for name in _VML_FUNCTIONS:
            getattr(torch, name)(x)
            n += 1
    return n


warm_vml()


BF16_SETTINGS = ("auto", "on", "off", True, False)  # a recipe's or a study's bf16 (YAML may give a bool)


def bf16_supported() -> bool:
    """Whether this CPU runs bf16 matrix products natively (AMX or AVX512-BF16), per ``/proc/cpuinfo``."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def use_bf16(value, device: torch.device) -> bool:
    """bf16 autocast for ``value`` ``"auto"`` (on where the CPU has native bf16, off on other devices), ``"on"`` /
    ``True`` or ``"off"`` / ``False``; anything else is one error.

    Examples:
        >>> cpu, cuda = torch.device("cpu"), torch.device("cuda")
        >>> use_bf16("off", cpu), use_bf16("on", cpu), use_bf16("auto", cuda)
        (False, True, False)
    """
    if value not in BF16_SETTINGS:
        raise OffroadError(f"bf16 must be auto, on or off, got {value!r}")
    if value in (True, False, "on", "off"):
        return value in (True, "on")
    return device.type == "cpu" and bf16_supported()
