"""Shared fixtures: locating the original human models in ../shared/data/knox-mc-hhat."""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HHAT_DIR = REPO.parent / "shared" / "data" / "knox-mc-hhat"


@pytest.fixture
def knox_hhat_dir() -> Path:
    """The original human models; skips when ../shared/data/knox-mc-hhat is absent."""
    if not HHAT_DIR.is_dir():
        pytest.skip(f"original Ĥ models not found at {HHAT_DIR} (../shared/data/knox-mc-hhat)")
    return HHAT_DIR
