"""Reading files: motion files by suffix (mocap.files) and label CSVs (corpus.labels), on the real
shared recordings and on small written files."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from affectmotion.corpus.labels import finite_number, label_for, read_label_rows, read_labels
from affectmotion.errors import ConfigError, DataNotFoundError, MocapFormatError
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.files import read_motion
from affectmotion.mocap.positions import PointMotion, read_position_csv
from affectmotion.mocap.skeleton import Motion

WALK = "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh"
MODA_CSV = "moda/positions/AV_StraightWalk_Mered_HVLA.csv"


# -- motion files --------------------------------------------------------------------------------
def test_read_motion_picks_the_reader_by_suffix(data_root: Path, tmp_path: Path) -> None:
    walk = read_motion(data_root / WALK)
    assert isinstance(walk, Motion)
    np.testing.assert_array_equal(walk.values, read_bvh(data_root / WALK).values)
    # the suffix in any case
    upper = tmp_path / "walk.BVH"
    shutil.copy(data_root / WALK, upper)
    assert read_motion(upper).n_frames == walk.n_frames

    csv = read_motion(data_root / MODA_CSV)  # the one .skel beside it, 120 fps
    assert isinstance(csv, PointMotion) and csv.fps == 120.0
    np.testing.assert_array_equal(csv.positions, read_position_csv(data_root / MODA_CSV).positions)
    skel = data_root / "moda/positions/ECU3.skel"
    at30 = read_motion(str(data_root / MODA_CSV), skel, fps=30.0)
    assert at30.fps == 30.0 and at30.names == csv.names
    assert read_motion(data_root / WALK, fps=30.0).fps == walk.fps  # a BVH states its own rate


def test_read_motion_errors_name_the_file(tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("hello")
    with pytest.raises(MocapFormatError, match=r"notes\.txt: not a motion file \(\.txt\)"):
        read_motion(notes)
    with pytest.raises(MocapFormatError, match="no suffix"):
        read_motion(tmp_path / "take")
    with pytest.raises(MocapFormatError, match=r"missing\.bvh: no such file"):
        read_motion(tmp_path / "missing.bvh")
    broken = tmp_path / "broken.bvh"
    broken.write_text("HIERARCHY\nROOT Hips\n{\n")
    with pytest.raises(MocapFormatError, match=r"broken\.bvh:\d+"):
        read_motion(broken)
    lonely = tmp_path / "lonely.csv"  # no .skel beside it
    lonely.write_text("0,0,0\n")
    with pytest.raises(MocapFormatError, match=r"lonely\.csv: needs a skeleton"):
        read_motion(lonely)


# -- label CSVs ----------------------------------------------------------------------------------
def test_label_rows_values_zones_extras_and_lines(tmp_path: Path) -> None:
    f = tmp_path / "labels.csv"
    f.write_text(
        "# commanded affect of the takes\n"
        "\n"
        "File,Valence,Arousal,Zone,Take\n"
        "a.bvh,0.5,-1,,3\n"
        "# b is a zone centre\n"
        "b.bvh,,,hvla,\n"
        'c.bvh,,,,"x, y"\n'
        "d.bvh,0.25,,,\n"
    )
    rows = read_label_rows(f)
    assert [r.file for r in rows] == ["a.bvh", "b.bvh", "c.bvh", "d.bvh"]
    assert [r.line for r in rows] == [4, 6, 7, 8]  # lines in the file, comments counted
    assert rows[0].affect == (0.5, -1.0) and rows[0].extra == {"Take": "3"}
    assert rows[1].affect == (1.0, -1.0)
    assert rows[2].affect is None and rows[2].extra == {"Take": "x, y"}
    assert (rows[3].valence, rows[3].arousal, rows[3].affect) == (0.25, None, None)
    # read_labels wants every row labelled and names the one that is not
    with pytest.raises(ConfigError, match=r"labels\.csv:7: c\.bvh has no affect label"):
        read_labels(f)
    g = tmp_path / "zones.csv"
    g.write_text("name,zone\nx,NVLA\ny,LVHA\n")
    assert read_labels(g) == {"x": (0.0, -1.0), "y": (-1.0, 1.0)}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("valence,arousal\n1,1\n", r"bad\.csv:1: the header needs a file column"),
        ("file,valence\nx,1\n", r"bad\.csv:1: the header needs valence and arousal"),
        ("file,valence,arousal\nx,high,0\n", r"bad\.csv:2: valence 'high' is not a number"),
        ("file,valence,arousal\nx,0,inf\n", r"bad\.csv:2: arousal 'inf' is not a finite"),
        ("file,zone\nx,QQQQ\n", r"bad\.csv:2: not a zone code: 'QQQQ'"),
        ("file,valence,arousal\nx,0,0,7\n", r"bad\.csv:2: more fields than the header"),
        ("path,valence,arousal\n ,0,0\n", r"bad\.csv:2: empty path"),
        ("file,valence,arousal\nx,0,0\nx,1,1\n", r"bad\.csv:3: x is listed twice"),
        ("# only a comment\n\n", r"bad\.csv:1: no header"),
    ],
)
def test_label_csv_errors_name_file_and_line(tmp_path: Path, text: str, match: str) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=match):
        read_label_rows(bad)


def test_label_csv_unreadable(tmp_path: Path) -> None:
    with pytest.raises(DataNotFoundError, match=r"none\.csv: label file not found"):
        read_label_rows(tmp_path / "none.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ConfigError, match=r"bin\.csv: cannot read"):
        read_label_rows(tmp_path / "bin.csv")
    # a trailing empty cell is not an extra field
    ok = tmp_path / "ok.csv"
    ok.write_text("file,valence,arousal\nx,0,1,\n")
    assert read_labels(ok) == {"x": (0.0, 1.0)}


def test_label_for_matches_path_relative_path_name_and_stem(tmp_path: Path) -> None:
    sub = tmp_path / "takes"
    sub.mkdir()
    f = sub / "walk_01.bvh"
    labels = {"takes/walk_01.bvh": 1, "walk_01.bvh": 2, "walk_01": 3}
    assert label_for(f, labels, tmp_path) == 1
    assert label_for(f, labels) == 2
    assert label_for(f, {"walk_01": 3}) == 3
    assert label_for(f, {str(f): 0, **labels}, tmp_path) == 0
    assert label_for(f, {"other.bvh": 9}) is None


def test_finite_number_names_the_place() -> None:
    assert finite_number(" 0.5 ", "x") == 0.5
    with pytest.raises(ConfigError, match=r"^labels\.csv:3: valence 'high' is not a number$"):
        finite_number("high", "labels.csv:3: valence")
    with pytest.raises(ConfigError, match="'-inf' is not a finite number"):
        finite_number("-inf", "--context tempo:")
