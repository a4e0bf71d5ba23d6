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


def test_configure_streaming_picks_workers_threads_and_restores(monkeypatch):
    """Frames side by side on CPUs (at most 4 workers, cores // workers threads each), 1 worker for the exact
    path and under CUDA; torch's thread count comes back on exit, also after an error."""
    monkeypatch.setattr(dv.os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    before = torch.get_num_threads()
    with dv.configure_streaming() as s:
        assert (s["workers"], s["torch_threads"]) == (4, 2) and torch.get_num_threads() == 2
    with dv.configure_streaming(exact=True) as s:
        assert (s["workers"], s["torch_threads"]) == (1, 8)
    assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError), dv.configure_streaming(threads=1):
        raise RuntimeError("stop")
    assert torch.get_num_threads() == before
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    with dv.configure_streaming() as s:
        assert s["workers"] == 1
    if dv.platform.libc_ver()[0] == "glibc" and not dv.os.environ.get("MALLOC_MMAP_THRESHOLD_"):
        assert s["allocator"].startswith("glibc")
    assert torch.get_num_threads() == before


def _sqrt_rel_error() -> float:
    """Largest relative error of torch's float32 sqrt against numpy's correctly rounded one, on 2 threads."""
    import numpy as np

    x = torch.logspace(-30, 30, 60_000, dtype=torch.float32)  # above the grain size: both threads get a chunk
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        got = x.sqrt().double().numpy()
    finally:
        torch.set_num_threads(before)
    ref = np.sqrt(x.numpy()).astype(np.float64)
    return float(np.max(np.abs(got - ref) / ref))


def test_warm_vml_calls_every_mkl_function_serially_and_sqrt_is_accurate_on_two_threads():
    """MKL's VML race (about 1 process in 15 computed half of Adam's first sqrt to ~12 bits) is avoided by one
    serial call of each VML function at import: each is a torch function, all are called, and afterwards a
    2-thread sqrt is within float rounding (the race's outcome was 3e-4)."""
    assert all(callable(getattr(torch, f, None)) for f in dv._VML_FUNCTIONS)
    calls = []
    real = {f: getattr(torch, f) for f in dv._VML_FUNCTIONS}
    for f, fn in real.items():
        setattr(torch, f, lambda x, _f=f, _fn=fn: (calls.append((_f, x.dtype, x.numel())), _fn(x))[1])
    try:
        assert dv.warm_vml() == 2 * len(dv._VML_FUNCTIONS)
    finally:
        for f, fn in real.items():
            setattr(torch, f, fn)
    assert {(f, d) for f, d, _ in calls} == {(f, d) for f in dv._VML_FUNCTIONS for d in (torch.float32, torch.float64)}
    assert max(n for _, _, n in calls) < 2048  # below every grain size: the calls run on this thread alone
    assert _sqrt_rel_error() < 2e-7


def test_bf16_setting_resolves_per_device_and_reaches_the_study_config(monkeypatch):
    """``bf16: auto`` follows the CPU's flags (on a CUDA device it stays off), on / off are as said, anything else
    is one error; the study's ``pipeline.train_config`` hands the resolved value to the TrainConfig."""
    from offroadlib import device as dv
    from offroadlib.errors import OffroadError
    from offroadlib.study import pipeline

    cpu = torch.device("cpu")
    for has in (True, False):
        monkeypatch.setattr(dv, "bf16_supported", lambda has=has: has)
        assert dv.use_bf16("auto", cpu) is has
        assert dv.use_bf16("auto", torch.device("cuda")) is False
        assert pipeline.train_config("BG256", 640, 96, 32, 4, 4, 2, 1e-3, 0.07, 8, 0, "cpu", bf16="auto").bf16 is has
    assert dv.use_bf16("on", cpu) and dv.use_bf16(True, cpu) and not dv.use_bf16("off", cpu)
    assert pipeline.train_config("BG256", 640, 96, 32, 4, 4, 2, 1e-3, 0.07, 8, 0, "cpu").bf16 is False  # default off
    with pytest.raises(OffroadError, match="bf16 must be auto, on or off"):
        dv.use_bf16("fast", cpu)
