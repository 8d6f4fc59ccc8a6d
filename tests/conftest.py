import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} not found (the shared/ folder beside the checkout)")
    return SHARED


@pytest.fixture(scope="session")
def repo_dir() -> Path:
    return REPO
