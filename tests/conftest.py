"""Shared fixtures. Real-data tests read ../shared/data relative to the repo root and skip when absent."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_data(name: str) -> Path:
    """Path of a real sample folder, or skip the test with the reason."""
    p = SHARED_DATA / name
    if not p.is_dir():
        pytest.skip(f"real sample data {p} is absent (it ships beside the project, not in it)")
    return p


@pytest.fixture
def shared():
    return shared_data


from drive_fixtures import tiny_drive  # noqa: E402,F401  (session fixture: a tiny synthetic drive and run folder)
