"""Outputs that cannot be written, resource bombs and stale temporary files (issue 21, items 1,
6 and 9): every case is one line on stderr, exit status 2, and nothing partial left behind (nor
anything else of a failed run: earlier clips of --count, a log it began, an empty database).

Unwritable outputs are real: a parent that is a file, a read-only tmpfs and a full tmpfs (mounted
here, which needs root: skipped otherwise), and a file-size limit (``RLIMIT_FSIZE``, any user).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from affectmotion.atomic import (
    STALE_AFTER_S,
    atomic_write,
    atomic_write_bytes,
    ensure_dir,
    remove_stale_temps,
    stale_temps,
)
from affectmotion.cli.main import main
from affectmotion.errors import ConfigError, OutputError

D2 = "bandai/dataset-2-walk/data"


def one_line_error(capsys, rc: int, *needles: str) -> str:
    """Assert exit 2 and exactly one ``affectmotion: error:`` line holding ``needles``."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("affectmotion: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def temps_under(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if ".tmp" in p.name]


# -- inputs, made once -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Path:
    """A generated 1,100-frame walk (BVH) of the shipped model."""
    out = tmp_path_factory.mktemp("walk") / "walk.bvh"
    args = ["generate", "--valence", "0", "--arousal", "0", "--frames", "1100", "--seed", "1"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def manifest(data_root: Path, tmp_path_factory) -> Path:
    lines = ["path,valence,arousal"]
    for style, a in (("active", 1.0), ("normal", 0.0), ("exhausted", -1.0)):
        lines.append(f"{data_root / D2 / f'dataset-2_walk_{style}_001.bvh'},0.0,{a}")
    path = tmp_path_factory.mktemp("corpus") / "walks.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def train_args(manifest: Path, out: Path) -> list[str]:
    small = ["--config", "small", "--hidden", "8", "--factors", "4", "--epochs", "1"]
    where = ["--allow-outside-paths", "--out", str(out), "--quiet"]
    return ["train", "--corpus", str(manifest), *small, "--holdout", "none", *where]


def commands(walk: Path, manifest: Path, out_dir: Path) -> dict[str, tuple[list[str], Path]]:
    """Each command that writes files: (arguments, the output it names)."""
    gen = ["generate", "--valence", "0", "--arousal", "0", "--frames", "200", "--quiet"]
    cases = {
        "generate": (gen, out_dir / "g.bvh"),
        "render-png": (["render", str(walk), "--quiet"], out_dir / "r.png"),
        "render-gif": (["render", str(walk), "--frames", "60", "--quiet"], out_dir / "r.gif"),
        "render-mp4": (["render", str(walk), "--frames", "60", "--quiet"], out_dir / "r.mp4"),
        "roundtrip": (["data", "roundtrip", str(walk)], out_dir / "rt.bvh"),
        "evaluate": (["evaluate", "--files", str(walk), "--quiet"], out_dir / "ev"),
    }
    out = {k: ([*a, "--out", str(p)], p) for k, (a, p) in cases.items()}
    out["train"] = (train_args(manifest, out_dir / "m.npz"), out_dir / "m.npz")
    return out


COMMANDS = ["generate", "render-png", "render-gif", "render-mp4", "roundtrip", "evaluate", "train"]


# -- a parent that is a file -------------------------------------------------------------------
@pytest.mark.parametrize("name", COMMANDS)
def test_a_parent_that_is_a_file(name, walk, manifest, tmp_path, capsys) -> None:
    blocker = tmp_path / "notafolder"
    blocker.write_text("a file\n")
    args, out = commands(walk, manifest, blocker / "sub")[name]
    line = one_line_error(capsys, main(args), str(out), "notafolder is a file, not a folder")
    assert "Traceback" not in line
    assert blocker.read_text() == "a file\n" and temps_under(tmp_path) == []


def test_atomic_write_reasons(tmp_path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match=r"f/a\.npz: cannot write: .*f is a file, not a folder"):
        atomic_write_bytes(tmp_path / "f" / "a.npz", b"data")
    with pytest.raises(OutputError, match=r"f: cannot write: it is a file, not a folder"):
        ensure_dir(tmp_path / "f")
    (tmp_path / "d").mkdir()
    with pytest.raises(OutputError, match=r"d: cannot write: it is a folder"):
        atomic_write_bytes(tmp_path / "d", b"data")
    with pytest.raises(OutputError, match=r"cannot write: .*not a folder"):
        atomic_write_bytes("/proc/version/x.npz", b"data")
    # a read error inside the block is the caller's, not an output error
    with pytest.raises(FileNotFoundError), atomic_write(tmp_path / "ok.txt") as f:
        f.write((tmp_path / "missing.txt").read_text())
    assert temps_under(tmp_path) == [] and not (tmp_path / "ok.txt").exists()


# -- read-only and full file systems -----------------------------------------------------------
def _mount(where: Path, options: str) -> None:
    where.mkdir()
    cmd = ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)]
    try:
        done = subprocess.run(cmd, capture_output=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        pytest.skip("mount is not available here")
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.decode().strip()}")


@pytest.fixture
def read_only(tmp_path):
    where = tmp_path / "ro"
    _mount(where, "ro,size=64k")
    yield where
    subprocess.run(["umount", "-l", str(where)], capture_output=True, timeout=20)


@pytest.fixture
def full(tmp_path):
    """A 64 KiB tmpfs filled up by one file."""
    where = tmp_path / "full"
    _mount(where, "size=64k")
    fill(where)
    yield where
    subprocess.run(["umount", "-l", str(where)], capture_output=True, timeout=20)


@pytest.mark.parametrize("name", COMMANDS)
def test_a_read_only_folder(name, walk, manifest, read_only, capsys) -> None:
    args, out = commands(walk, manifest, read_only)[name]
    one_line_error(capsys, main(args), str(out), "read-only file system")
    assert list(read_only.iterdir()) == []


@pytest.mark.parametrize("name", COMMANDS)
def test_a_full_disk(name, walk, manifest, full, capsys) -> None:
    """A disk already full: refused at the write, or before a long run (train, evaluate)."""
    args, out = commands(walk, manifest, full)[name]
    one_line_error(capsys, main(args), out.name, "no space left on the device")
    assert [p.name for p in full.iterdir()] == ["filler"]


@pytest.mark.parametrize("name", ["m.npz", "run/m.npz"])
def test_disk_full_during_training(name, manifest, tmp_path, capsys) -> None:
    """Room for the start of the run (its log) but not for the checkpoint: one line, and no
    temp file, nor the log this run began, nor the folder it made for them."""
    where = tmp_path / "small"
    _mount(where, "size=16k")
    try:
        rc = main(train_args(manifest, where / name))
        one_line_error(capsys, rc, "m.npz: cannot write: no space left on the device")
        assert list(where.iterdir()) == []
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True, timeout=20)


def test_a_failed_resume_keeps_the_log_it_appended_to(manifest, tmp_path, capsys) -> None:
    where = tmp_path / "small"
    _mount(where, "size=512k")
    try:
        assert main(train_args(manifest, where / "m.npz")) == 0
        log = (where / "m.log.jsonl").read_text()
        assert '"epoch": 1' in log
        fill(where)
        resume = ["train", "--out", str(where / "m.npz"), "--resume", "--epochs", "2"]
        one_line_error(capsys, main([*resume, "--allow-outside-paths", "--quiet"]), "no space")
        assert (where / "m.log.jsonl").read_text() == log and temps_under(where) == []
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True, timeout=20)


@pytest.fixture
def room_for_one_clip(tmp_path):
    """A 200 KiB tmpfs: room for one 200-frame clip (~140 KB), not two."""
    where = tmp_path / "small"
    _mount(where, "size=200k")
    yield where
    subprocess.run(["umount", "-l", str(where)], capture_output=True, timeout=20)


GEN3 = ["generate", "--valence", "0", "--arousal", "0", "--frames", "200", "--count", "3"]


def test_a_disk_full_at_a_later_clip_leaves_none_of_the_run(room_for_one_clip, capsys) -> None:
    """--count 3 on a disk full at the second clip: the first is removed too; files that were
    there before (one of the run's own names among them) stay as they were."""
    where = room_for_one_clip
    (where / "notes.txt").write_text("mine\n")
    (where / "g_002.bvh").write_text("old\n")
    rc = main([*GEN3, "--seed", "1", "--quiet", "--out", str(where / "g.bvh")])
    one_line_error(capsys, rc, "g_001.bvh: cannot write: no space left on the device")
    assert sorted(p.name for p in where.iterdir()) == ["g_002.bvh", "notes.txt"]
    assert (where / "g_002.bvh").read_text() == "old\n"


def test_a_disk_full_at_a_later_csv_leaves_no_skeleton_or_folder(room_for_one_clip, capsys):
    where = room_for_one_clip
    out = where / "sub" / "deeper" / "c.csv"
    rc = main([*GEN3, "--seed", "1", "--quiet", "--format", "csv", "--out", str(out)])
    one_line_error(capsys, rc, "c_001.csv: cannot write: no space left on the device")
    assert list(where.iterdir()) == []  # nor the .skel, the first CSV, its sidecar, sub/


# -- the study's database ----------------------------------------------------------------------
@pytest.mark.parametrize("fs", ["read_only", "full"])
def test_the_study_database_cannot_be_written(fs, request, tmp_path, capsys) -> None:
    from affectmotion.apps.study.storage import StudyStore
    from test_study_helpers import make_study

    where = request.getfixturevalue(fs)
    before = sorted(p.name for p in where.iterdir())
    reason = {"read_only": "read-only file system", "full": "no space left on the device"}[fs]
    db = where / "study.sqlite"
    with pytest.raises(
        OutputError, match=f"study.sqlite: cannot write the study database: {reason}"
    ):
        StudyStore(db, ["clip_0001"])
    make_study(tmp_path / "study", [("recorded", 0.0, 0.0)])
    rc = main(["study", "serve", str(tmp_path / "study"), "--db", str(db), "--port", "0"])
    one_line_error(capsys, rc, str(db), reason)
    assert sorted(p.name for p in where.iterdir()) == before  # no empty database left


def test_a_study_database_on_a_file_system_made_read_only(tmp_path) -> None:
    from affectmotion.apps.study.storage import StudyStore

    where = tmp_path / "m"
    _mount(where, "size=256k")
    try:
        StudyStore(where / "study.sqlite", ["clip_0001"]).close()
        size = (where / "study.sqlite").stat().st_size
        subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True, timeout=20)
        with pytest.raises(OutputError, match=r"study\.sqlite: .* database: read-only file system"):
            StudyStore(where / "study.sqlite", ["clip_0001"])
        assert [p.name for p in where.iterdir()] == ["study.sqlite"]  # kept, whole
        assert (where / "study.sqlite").stat().st_size == size
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True, timeout=20)


def fill(where: Path) -> None:
    """Fill the file system of ``where`` with one file, ``filler``."""
    fd = os.open(where / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError:
        pass
    finally:
        os.close(fd)


def test_a_full_disk_keeps_the_old_file(full) -> None:
    with pytest.raises(OutputError, match="no space left"):
        atomic_write_bytes(full / "filler", b"new")  # the old content stays whole
    assert (full / "filler").stat().st_size > 0 and [p.name for p in full.iterdir()] == ["filler"]


def test_a_file_size_limit_any_user(tmp_path) -> None:
    """Without root: a file-size limit makes the write fail (EFBIG) in a child process."""
    code = textwrap.dedent(f"""
        import resource, signal, sys
        from affectmotion.cli.main import main
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        sys.exit(main(["generate", "--valence", "0", "--arousal", "0", "--frames", "100",
                       "--quiet", "--out", {str(tmp_path / "g.bvh")!r}]))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert "g.bvh: cannot write: file too large" in lines[0]
    assert list(tmp_path.iterdir()) == []


# -- resource bombs ----------------------------------------------------------------------------
GEN = ["generate", "--valence", "0", "--arousal", "0"]
BOMBS = {
    "frames": ([*GEN, "--frames", "10000000000"], "--frames 10000000000: at most 1000000"),
    "count": ([*GEN, "--count", "200000", "--frames", "10"], "--count 200000: at most 1000"),
    "total": ([*GEN, "--count", "1000", "--frames", "10000"], "at most 1000000 frames in all"),
    "gibbs": ([*GEN, "--frames", "10", "--gibbs", "100000000"], "--gibbs 100000000: at most"),
    "hold": ([*GEN, "--frames", "10", "--to-valence", "1", "--hold", "1e12"], "--hold 1e+12"),
    "ramp": ([*GEN, "--frames", "10", "--to-arousal", "1", "--transition", "1e9s"], "--transi"),
}
RENDER = {
    "fps-gif": (["--fps", "100000", "--frames", "20"], ".gif", "--fps must be in (0, 240]"),
    "fps-0": (["--fps", "0"], ".png", "--fps must be in (0, 240]"),
    "fps-neg": (["--fps=-1"], ".png", "--fps must be in (0, 240]"),
    "fps-nan": (["--fps", "nan"], ".png", "--fps must be in (0, 240]"),
    "fps-inf": (["--fps", "inf"], ".mp4", "--fps must be in (0, 240]"),
    "fps-nan-gif": (["--fps", "nan"], ".gif", "--fps must be in (0, 240]"),
    "grid": (["--grid", "30x30", "--frames", "5"], ".gif", "more than 8192 a side"),
    "size": (["--size", "100000x100000"], ".mp4", "32..8192 pixels a side"),
    "strip": (["--every", "1"], ".png", "1100 poses, more than 1000"),
}


@pytest.mark.parametrize("name", sorted(BOMBS))
def test_generate_bombs_are_refused_at_once(name, tmp_path, capsys) -> None:
    args, needle = BOMBS[name]
    t0 = time.perf_counter()
    one_line_error(capsys, main([*args, "--out", str(tmp_path / "g.bvh")]), needle)
    assert time.perf_counter() - t0 < 10 and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("frame", ["10000000000", "1e300", "1000000"])
def test_a_schedule_keyframe_too_far(frame, tmp_path, capsys) -> None:
    sched = tmp_path / "s.csv"
    sched.write_text(f"frame,valence,arousal\n0,0,0\n{frame},1,1\n")
    rc = main(["generate", "--schedule", str(sched), "--out", str(tmp_path / "g.bvh")])
    one_line_error(capsys, rc, "s.csv:3:", "below frame 1000000")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]


@pytest.mark.parametrize("name", sorted(RENDER))
def test_render_bombs_and_bad_rates(name, walk, tmp_path, capsys) -> None:
    args, suffix, needle = RENDER[name]
    out = tmp_path / f"r{suffix}"
    one_line_error(capsys, main(["render", str(walk), *args, "--out", str(out), "--quiet"]), needle)
    assert list(tmp_path.iterdir()) == []


def test_the_library_checks_memory_before_allocating() -> None:
    from affectmotion.generate import constant
    from affectmotion.generate.sampler import check_memory, generate
    from affectmotion.generate.schedule import Schedule
    from affectmotion.model.checkpoint import load_checkpoint
    from affectmotion.pretrained import resolve_model

    with pytest.raises(ConfigError, match=r"need about .* GiB of memory"):
        check_memory(1, 10**10, 66)
    ckpt = load_checkpoint(resolve_model(None))
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="frames need about"):
        generate(ckpt, constant(0.0, 0.0), 10**10, rng=0)
    with pytest.raises(ConfigError, match=r"clip\(s\) of 10 frames need"):
        generate(ckpt, constant(0.0, 0.0), 10, count=10**9, rng=0)
    with pytest.raises(ConfigError, match="below frame 1000000"):
        Schedule([0, 10**10], [[0.0, 0.0], [1.0, 1.0]])
    assert time.perf_counter() - t0 < 5


# -- stale temporary files ---------------------------------------------------------------------
def killed_mid_write(target: Path) -> Path:
    """A child process SIGKILLed in the middle of an atomic write of ``target``: its temp file."""
    code = textwrap.dedent(f"""
        import os, signal
        from affectmotion.atomic import atomic_write
        with atomic_write({str(target)!r}, "wb") as f:
            f.write(b"half a checkpoint")
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert done.returncode == -signal.SIGKILL, done.stderr
    (left,) = stale_temps(target)
    assert left.name.startswith(f".{target.name}.") and left.name.endswith(".tmp")
    return left


def test_later_writes_remove_old_stale_temps_only(tmp_path) -> None:
    target = tmp_path / "m.npz"
    left = killed_mid_write(target)
    other = tmp_path / f".{target.name}x.abcdefgh.tmp"  # another target's: never touched
    other.write_bytes(b"")
    atomic_write_bytes(target, b"one")  # a fresh temp may be a running write: kept
    assert left.exists()
    old = time.time() - STALE_AFTER_S - 5
    os.utime(left, (old, old))
    os.utime(other, (old, old))
    atomic_write_bytes(target, b"two")
    assert not left.exists() and other.exists() and target.read_bytes() == b"two"
    assert remove_stale_temps(target) == [] and stale_temps(target.with_name("m.npzx")) == [other]


def test_resume_removes_stale_temps_and_says_so(manifest, tmp_path, capsys) -> None:
    out = tmp_path / "m.npz"
    assert main(train_args(manifest, out)) == 0
    left = killed_mid_write(out)
    capsys.readouterr()
    resume = ["train", "--out", str(out), "--resume", "--epochs", "2", "--allow-outside-paths"]
    assert main(resume) == 0
    err = capsys.readouterr().err
    assert f"removed 1 stale temporary file(s) of {out}" in err, err
    assert not left.exists() and stale_temps(out) == []
