"""Device selection: CPU by default, CUDA when present and asked for with ``"auto"``.

A CUDA machine with the pinned CPU wheel of torch would silently train on the CPU: ``"auto"`` then
warns once (:func:`gpu_warning`) and says how to install the CUDA build of the same torch version
(``make venv TORCH_INDEX=https://download.pytorch.org/whl/cu126``, README).
"""
from __future__ import annotations

import glob
import shutil
import warnings

import torch

from .errors import OffroadError

__all__ = ["resolve_device", "gpu_present", "gpu_warning"]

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
