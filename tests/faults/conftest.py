"""Fault suite: the ``fault`` recorder fixture and the ``faults: N tried, ...`` summary line."""
from __future__ import annotations

import pytest

from .faultkit import RECORDER, Fault, make_dataset


@pytest.fixture
def fault(request, capsys):
    """Run and record bad-input cases (see :mod:`faultkit`)."""
    return Fault(request.node.nodeid, request.node.get_closest_marker("xfail") is not None, capsys)


@pytest.fixture
def dataset(tmp_path):
    """A tiny valid dataset; returns its manifest path."""
    return make_dataset(tmp_path / "ds")


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    n, ok, bad, known = RECORDER.counts()
    if not n:
        return
    line = f"faults: {n} tried, {ok} refused cleanly, {bad} crashed"
    if bad:
        line += f" ({known} of them known bugs marked xfail)"
    terminalreporter.write_sep("=", "fault suite")
    terminalreporter.write_line(line)
    for c in RECORDER.cases:
        if not c.refused:
            terminalreporter.write_line(f"  crashed: {c.test} [{c.name}]: {c.reason.splitlines()[0][:200]}")
