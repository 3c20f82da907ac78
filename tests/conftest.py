"""Shared pytest fixtures: the real mocap data root.

The data root is ``$AFFECTMOTION_DATA`` if set, else ``../shared/data`` relative to the repository
root.  Real-data tests must fail (not skip) when it is missing, so CI cannot pass vacuously.
"""

from __future__ import annotations

import os

# One BLAS thread: the suite's matrices are small, and on this shared 2-core machine threaded
# OpenBLAS runs a small training ~20x slower. Set before NumPy is first imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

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


# -- the shared files, parsed once per session ---------------------------------------------------


@pytest.fixture(scope="session")
def all_bvh_paths(data_root: Path) -> list[Path]:
    """Every BVH file under the data root, sorted."""
    paths = sorted(data_root.rglob("*.bvh"))
    assert paths, f"no BVH files under {data_root}"
    return paths


@pytest.fixture(scope="session")
def all_bvh(all_bvh_paths: list[Path]):
    """``{path: Motion}`` for every shared BVH file (parsed once per test session)."""
    from affectmotion.mocap.bvh import read_bvh

    return {p: read_bvh(p) for p in all_bvh_paths}


@pytest.fixture(scope="session")
def bandai_walk_paths(data_root: Path) -> list[Path]:
    """Bandai walking clips: dataset-1 ``walk_*`` (both takes) and all of dataset-2 walk."""
    d1 = sorted((data_root / "bandai/dataset-1/data").glob("dataset-1_walk_*.bvh"))
    d2 = sorted((data_root / "bandai/dataset-2-walk/data").glob("*.bvh"))
    assert len(d1) == 30, f"expected 30 dataset-1 walk clips, found {len(d1)}"
    assert len(d2) == 175, f"expected 175 dataset-2 walk clips, found {len(d2)}"
    return d1 + d2


@pytest.fixture(scope="session")
def moda_bvh_paths(data_root: Path) -> list[Path]:
    paths = sorted((data_root / "moda/bvh").glob("*.bvh"))
    assert len(paths) == 5, f"expected the 5 MoDa BVH clips, found {len(paths)}"
    return paths


@pytest.fixture(scope="session")
def moda_csv_paths(data_root: Path) -> list[Path]:
    """The nine MoDa position CSVs (one per valence/arousal zone; ``tpose.csv`` excluded)."""
    paths = sorted((data_root / "moda/positions").glob("AV_*.csv"))
    assert len(paths) == 9, f"expected the 9 MoDa position CSVs, found {len(paths)}"
    return paths


@pytest.fixture(scope="session")
def moda_csv(moda_csv_paths: list[Path]):
    """``{path: PointMotion}`` for the nine MoDa position CSVs."""
    from affectmotion.mocap.positions import read_position_csv

    return {p: read_position_csv(p) for p in moda_csv_paths}


# The frame counts of the MoDa position CSVs, as ../shared/data/README.md states them
# ("Frames: HVHA 301, HVLA 701, ..."), at their native rate.
@pytest.fixture(scope="session")
def moda_position_frames() -> dict[str, int]:
    return {
        "HVHA": 301,
        "HVLA": 701,
        "HVNA": 401,
        "LVHA": 221,
        "LVLA": 1501,
        "LVNA": 901,
        "NVHA": 351,
        "NVLA": 1101,
        "NVNA": 801,
    }


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium (Playwright) for a module's browser tests."""
    from playwright.sync_api import sync_playwright

    from _browser import launch_chromium

    with sync_playwright() as pw:
        b = launch_chromium(pw)
        try:
            yield b
        finally:
            b.close()
