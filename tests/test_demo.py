"""The out-of-the-box demo: the README's main command, in-process and in a clean environment."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import venv
from pathlib import Path

import imageio.v3 as iio
import numpy as np
from PIL import Image

from affectmotion.affect import ZONES
from affectmotion.cli.main import main
from affectmotion.mocap.bvh import read_bvh
from affectmotion.pretrained import default_model_path

REPO = Path(__file__).resolve().parents[1]
DEMO_SECONDS_LIMIT = 120.0  # issue 8: the demo completes in under 2 minutes on this machine


def check_demo_folder(out: Path, min_frames: int) -> None:
    """Every promised file exists, BVH files are valid walks, renders are non-empty."""
    bvh = sorted(out.rglob("*.bvh"))
    assert {p.stem for p in (out / "zones").glob("*.bvh")} == set(ZONES)
    assert len(list((out / "transitions").glob("*_to_*.bvh"))) == 4
    assert len(list((out / "exaggeration").glob("*.bvh"))) == 2
    skeleton = read_bvh(bvh[0]).skeleton
    for path in bvh:
        m = read_bvh(path)
        assert m.n_frames >= min_frames and m.fps == 30.0
        assert m.skeleton.same_structure(skeleton)
        pos = m.positions()
        assert np.all(np.isfinite(pos))
        hips = pos[:, skeleton.index("Hips")]
        assert hips[:, 1].min() > 40.0, f"{path.name}: the figure is not upright"
    for png in out.rglob("*.png"):
        pixels = np.asarray(Image.open(png).convert("L"))
        assert pixels.min() < 128 and pixels.max() > 200, f"{png.name} is blank"
    for mp4 in out.rglob("*.mp4"):
        frames = iio.imread(mp4)
        assert frames.shape[0] >= min_frames // 2 and frames.std() > 1.0
    index = (out / "index.html").read_text(encoding="utf-8")
    for path in [*bvh, *out.rglob("*.png"), *out.rglob("*.mp4")]:
        assert path.relative_to(out).as_posix() in index


def test_the_demo_runs_in_process_with_the_shipped_model(tmp_path: Path, capsys) -> None:
    assert default_model_path().is_file()
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "60", "--quiet"]) == 0
    assert str(out.resolve()) in capsys.readouterr().out
    check_demo_folder(out, min_frames=60)


def test_the_demo_refuses_bad_arguments(tmp_path: Path, capsys) -> None:
    assert main(["demo", "--out", str(tmp_path), "--frames", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--frames" in err[0]
    assert main(["demo", "--out", str(tmp_path), "--model", str(tmp_path / "nope.npz")]) == 2


def test_fresh_install_then_demo_in_a_clean_environment(tmp_path: Path, capsys) -> None:
    """``pip install .`` into a new venv (no site packages), then ``affectmotion demo``; prints
    the demo's time (the README quotes it), also when the test passes."""
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True, system_site_packages=False).create(env_dir)
    py = env_dir / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    install = subprocess.run(
        [str(py), "-m", "pip", "install", "-q", str(REPO)],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert install.returncode == 0, install.stderr[-2000:]
    out = tmp_path / "demo"
    t0 = time.perf_counter()
    run = subprocess.run(
        [str(env_dir / "bin" / "affectmotion"), "demo", "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=tmp_path,
    )
    seconds = time.perf_counter() - t0
    with capsys.disabled():
        print(f"\nfresh-install demo: {seconds:.1f} s", file=sys.stderr)
    assert run.returncode == 0, run.stderr[-2000:]
    assert seconds < DEMO_SECONDS_LIMIT, f"the demo took {seconds:.0f} s"
    # the package came from the venv, not from the source tree
    where = subprocess.run(
        [str(py), "-c", "import affectmotion; print(affectmotion.__file__)"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert str(env_dir) in where.stdout
    check_demo_folder(out, min_frames=180)
