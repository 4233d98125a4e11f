"""Shared fixtures. Data is built by the tests, never downloaded.

Fixture modules live beside this file (``fixtures_*.py``) and are imported here so that every
test folder can use them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fixtures_assess import *  # noqa: E402,F401,F403
from fixtures_calib import *  # noqa: E402,F401,F403
from fixtures_sim import *  # noqa: E402,F401,F403

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` when present; tests that need it skip cleanly otherwise."""
    d = SHARED / "data"
    if not d.is_dir():
        pytest.skip("../shared/data is not present")
    return d
