"""Issue 21's malformed-file corpus through every command that takes files.

The corpus (:mod:`_hostile_corpus`, generated in a temporary folder) is run, in process, through
``data check``, ``data roundtrip``, ``render`` (PNG), ``generate --seed-clip``, ``train --corpus``
(a manifest listing the file), ``study prepare`` and ``evaluate --files``, and through
``parse_bvh`` (what the live server's ``/api/bvh`` calls). A bad file gives exit status 2 and one
stderr line naming it, never a traceback; a good file gives a correct result (a written file reads
back). Deep hierarchies, frame-time bounds and short clips have their own tests in
``test_hostile_motion.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _hostile_corpus import case_kinds, make_corpus
from affectmotion.cli.main import main
from affectmotion.errors import MocapFormatError
from affectmotion.mocap.bvh import parse_bvh
from affectmotion.mocap.files import read_motion

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")  # no numpy warnings around errors


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, str]]:
    return make_corpus(tmp_path_factory.mktemp("hostile"))


KINDS = case_kinds()
CASES = sorted(KINDS)
BAD = [c for c in CASES if KINDS[c] == "error"]


def run(capsys: pytest.CaptureFixture, argv: list[str]) -> tuple[int, str, str]:
    """Exit status, stdout and stderr of one in-process command (no traceback escapes)."""
    capsys.readouterr()
    rc = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Traceback" not in out
    return rc, out, err


def assert_refused(rc: int, err: str, path: Path, name_only: bool = False) -> None:
    """Exit 2 with one error line naming the file (its name, where the message names a clip)."""
    assert rc == 2, err
    errors = [ln for ln in err.splitlines() if ln.startswith("affectmotion: error:")]
    assert len(errors) == 1, err
    line = errors[0]
    if name_only:
        assert path.stem in line, line
    elif ".skel" in line:  # a position CSV refused for its bone graph names the .skel beside it
        assert str(path.parent) in line, line
    else:
        assert str(path) in line, line


def test_the_corpus_has_every_kind_of_the_issue(corpus) -> None:
    assert len(corpus) >= 34 and len(BAD) >= 34
    for name in (
        "frame_time_1e300",
        "frame_time_1e-300",
        "angle_1e308",
        "position_1e200",
        "zero_frames",
        "chain_5001",
        "utf16",
        "directory",
        "csv_missing_skel",
    ):
        assert name in corpus


@pytest.mark.parametrize("case", CASES)
def test_data_check(corpus, capsys, case: str) -> None:
    path, expect = corpus[case]
    rc, out, err = run(capsys, ["data", "check", str(path)])
    if expect == "error":
        assert_refused(rc, err, path)
    else:
        assert rc == 0, err
        n = read_motion(path).n_frames
        row = next(ln for ln in out.splitlines() if ln.startswith(str(path)))
        assert f" {n} " in row


@pytest.mark.parametrize("case", CASES)
def test_data_roundtrip_writes_only_what_reads_back(corpus, capsys, tmp_path, case: str) -> None:
    path, expect = corpus[case]
    out_file = tmp_path / f"rt{path.suffix or '.bvh'}"
    rc, _out, err = run(capsys, ["data", "roundtrip", str(path), "--out", str(out_file)])
    if expect == "error" or case.endswith("one_frame"):  # roundtrip needs 2 frames
        assert_refused(rc, err, path)
        assert not out_file.exists() and not list(tmp_path.iterdir())
        return
    assert rc == 0, err
    skel = next(path.parent.glob("*.skel"), None) if path.suffix == ".csv" else None
    back, orig = read_motion(out_file, skel), read_motion(path)
    assert back.n_frames == orig.n_frames and back.fps == orig.fps


@pytest.mark.parametrize("case", CASES)
def test_render_png(corpus, capsys, tmp_path, case: str) -> None:
    path, expect = corpus[case]
    out_file = tmp_path / "r.png"
    rc, _out, err = run(
        capsys, ["render", str(path), "--out", str(out_file), "--frames", "8", "--quiet"]
    )
    if expect == "error":
        assert_refused(rc, err, path)
        assert not out_file.exists()
    elif expect in ("deep", "jump"):  # a 5,001-joint pole has no bone a figure could show;
        assert_refused(rc, err, path, name_only=True)  # a 90 km jump makes too wide a strip
    else:
        assert rc == 0, err
        from PIL import Image

        with Image.open(out_file) as im:
            assert im.size[0] > 10 and im.size[1] > 10


@pytest.mark.parametrize("case", CASES)
def test_generate_from_a_seed_clip(corpus, capsys, tmp_path, case: str) -> None:
    path, expect = corpus[case]
    out_file = tmp_path / "g.bvh"
    argv = [
        "generate",
        "--model",
        "bandai-walk",
        "--valence",
        "0",
        "--arousal",
        "0",
        "--seed-clip",
        str(path),
        "--frames",
        "4",
        "--gibbs",
        "2",
        "--seed",
        "1",
        "--out",
        str(out_file),
        "--quiet",
    ]
    rc, _out, err = run(capsys, argv)
    # a good file with another skeleton than the model's (or too short to seed) is refused too
    assert_refused(rc, err, path, name_only=expect != "error")
    assert not out_file.exists()


@pytest.mark.parametrize("case", CASES)
def test_train_on_a_manifest_listing_the_file(corpus, capsys, tmp_path, case: str) -> None:
    path, expect = corpus[case]
    manifest = path.parent / f"manifest_{tmp_path.name}.csv"
    manifest.write_text(f"path,valence,arousal\n{path.name},0.5,0.5\n")
    out_file = tmp_path / "m.npz"
    argv = [
        "train",
        "--corpus",
        str(manifest),
        "--config",
        "small",
        "--hidden",
        "8",
        "--factors",
        "4",
        "--epochs",
        "1",
        "--holdout",
        "none",
        "--out",
        str(out_file),
        "--quiet",
    ]
    try:
        rc, _out, err = run(capsys, argv)
    finally:
        manifest.unlink()
    if expect in ("ok", "jump"):
        assert rc == 0, err
        from affectmotion.model.checkpoint import load_checkpoint

        rep = load_checkpoint(out_file).representation
        assert np.isfinite(rep.std_).all() and np.isfinite(rep.mean_).all()
        return
    assert_refused(rc, err, path)
    if expect in ("short", "deep"):
        assert "no more frames than the model's order" in err
    assert not out_file.exists()


@pytest.mark.parametrize("case", CASES)
def test_study_prepare(corpus, capsys, tmp_path, case: str) -> None:
    path, expect = corpus[case]
    study = tmp_path / "study"
    argv = [
        "study",
        "prepare",
        "--clips",
        str(path),
        "--out",
        str(study),
        "--format",
        "gif",
        "--max-seconds",
        "0.3",
        "--kind",
        "recorded",
    ]
    rc, _out, err = run(capsys, argv)
    if expect == "error":
        assert_refused(rc, err, path)
    elif expect == "deep":
        assert rc == 2 and "no bones to draw" in err  # see test_render_png
    else:
        assert rc == 0, err
        assert any(study.rglob("*.gif"))


@pytest.mark.parametrize("case", BAD)
def test_evaluate_files_refuses_before_any_work(corpus, capsys, tmp_path, case: str) -> None:
    path, _expect = corpus[case]
    rc, _out, err = run(
        capsys, ["evaluate", "--files", str(path), "--out", str(tmp_path / "ev"), "--quiet"]
    )
    assert_refused(rc, err, path)
    assert not any((tmp_path / "ev").rglob("*"))  # no report (the folder itself may be made)


@pytest.mark.parametrize("case", [c for c in CASES if not c.startswith("csv_")])
def test_live_server_parser(corpus, case: str) -> None:
    """``/api/bvh`` hands the upload to ``parse_bvh``: every bad file is a MocapFormatError."""
    path, expect = corpus[case]
    raw = b"" if path.is_dir() else path.read_bytes()
    if expect == "error":
        with pytest.raises(MocapFormatError):
            parse_bvh(raw, "upload.bvh")
    else:
        m = parse_bvh(raw, "upload.bvh")
        assert m.n_frames >= 1 and np.isfinite(m.values).all()
