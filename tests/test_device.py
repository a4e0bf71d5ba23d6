"""Device selection and the GPU-present-but-unusable warning (no GPU needed)."""
import warnings

import pytest
import torch

from offroadlib import device as dv
from offroadlib.errors import OffroadError


def test_cpu_and_bad_device():
    assert dv.resolve_device("cpu").type == "cpu"
    with pytest.raises(OffroadError, match="unknown device"):
        dv.resolve_device("tpu9")


def test_warns_once_when_gpu_present_but_torch_cannot_use_it(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(dv, "gpu_present", lambda: True)
    monkeypatch.setattr(dv, "_warned", False)
    assert "TORCH_INDEX" in dv.gpu_warning()
    with pytest.warns(RuntimeWarning, match="GPU is present"):
        assert dv.resolve_device("auto").type == "cpu"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        dv.resolve_device("auto")  # only once


def test_no_warning_without_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(dv, "gpu_present", lambda: False)
    assert dv.gpu_warning() is None
