"""Shared pytest fixtures: the real mocap data root.

The data root is ``$AFFECTMOTION_DATA`` if set, else ``../shared/data`` relative to the repository
root.  Real-data tests must fail (not skip) when it is missing, so CI cannot pass vacuously.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def _data_root_path() -> Path:
    env = os.environ.get("AFFECTMOTION_DATA")
    if env:
        return Path(env)
    return REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_root() -> Path:
    """The shared mocap data directory; fails the test (never skips) if it is missing."""
    root = _data_root_path()
    if not root.is_dir():
        source = "$AFFECTMOTION_DATA" if os.environ.get("AFFECTMOTION_DATA") else "../shared/data"
        pytest.fail(
            f"mocap data root not found: {root} (from {source}); real-data tests need it. "
            "Set AFFECTMOTION_DATA to the shared data folder.",
            pytrace=False,
        )
    return root.resolve()
