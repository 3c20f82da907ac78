"""The MoDa position CSVs and the ECU3.skel bone graph: real files read correctly, written files
read back, malformed CSV and .skel files rejected with the file and line named."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from affectmotion.errors import MocapFormatError
from affectmotion.mocap.positions import (
    PointMotion,
    read_point_skeleton,
    read_position_csv,
    write_position_csv,
)


@pytest.fixture(scope="module")
def skel_path(data_root):
    return data_root / "moda/positions/ECU3.skel"


def test_skeleton_file(skel_path):
    sk = read_point_skeleton(skel_path)
    assert len(sk.names) == len(sk.raw_names) == 34 == len(set(sk.names))
    assert sk.parents[0] == -1 and (sk.parents[1:] >= 0).all()
    assert all(sk.parents[j] < j for j in range(1, 34))
    # the adjacency matrix, read independently: A[i, j] = 1 means i is the parent of j
    lines = skel_path.read_text().splitlines()
    adj = np.array([[int(c) for c in ln.split(",")] for ln in lines[1:] if ln.strip()])
    assert adj.shape == (34, 34) and adj.sum() == 33
    for j in range(1, 34):
        assert adj[sk.parents[j], j] == 1
    named = dict(zip(sk.names, sk.parents, strict=True))
    assert sk.names[named["LeftLeg"]] == "LeftUpLeg"
    assert sk.names[named["LeftUpLeg"]] == "Hips"
    assert sk.names[named["Head"]] == "Neck"
    assert "Head_end" in sk.names  # 'Site' is named after its parent


def test_every_position_csv_reads(moda_csv, skel_path, moda_position_frames):
    assert len(moda_csv) == 9
    for path, m in moda_csv.items():
        zone = path.stem.rsplit("_", 1)[1]
        assert m.n_frames == moda_position_frames[zone], path
        assert m.positions.shape == (m.n_frames, 34, 3)
        assert m.fps == 120.0 and m.name == path.stem and m.source == path
        assert np.isfinite(m.positions).all()
        # against a plain independent read of the numbers
        raw = np.loadtxt(path, delimiter=",")
        np.testing.assert_array_equal(m.positions.reshape(len(raw), -1), raw)
        # explicit .skel path gives the same
        again = read_position_csv(path, skel_path, fps=100.0)
        assert again.fps == 100.0
        np.testing.assert_array_equal(again.positions, m.positions)


def test_bone_graph_fits_the_recordings(moda_csv):
    """Bones of a rigid body keep their length through a recording, and Y is up."""
    for path, m in moda_csv.items():
        child = np.arange(1, 34)
        lengths = np.linalg.norm(m.positions[:, child] - m.positions[:, m.parents[child]], axis=-1)
        mean = lengths.mean(axis=0)
        real = mean > 1.0  # zero-length bones (e.g. duplicated hand points) have no shape
        assert (lengths.std(axis=0)[real] < 0.05 * mean[real]).all(), path
        head = m.positions[:, m.names.index("Head"), 1]
        toes = m.positions[:, m.names.index("LeftToeBase"), 1]
        assert (head > toes + 40).all()  # inches: a standing adult


def test_write_then_read(moda_csv, tmp_path, skel_path):
    for m in list(moda_csv.values())[:3]:
        out = tmp_path / "x.csv"
        write_position_csv(out, m)
        back = read_position_csv(out, skel_path)
        np.testing.assert_allclose(back.positions, m.positions, atol=1e-5)
        assert back.names == m.names
    bad = PointMotion(m.names, m.parents, m.positions[:2].copy(), 120.0)
    bad.positions[1, 3, 0] = np.inf
    with pytest.raises(MocapFormatError, match="non-finite"):
        write_position_csv(tmp_path / "inf.csv", bad)
    assert not (tmp_path / "inf.csv").exists()


# -- malformed CSV files -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_rows(moda_csv) -> list[str]:
    path = next(iter(moda_csv))
    return path.read_text().splitlines()[:40]


def _csv_cases(rows: list[str]) -> dict[str, tuple[bytes, int, str]]:
    def join(ls):
        return ("\n".join(ls) + "\n").encode()

    cases = {}
    ls = list(rows)
    ls[9] = ",".join(ls[9].split(",")[:-2])
    cases["short_row"] = (join(ls), 10, "row has 100 values, expected 102")
    ls = list(rows)
    ls[4] = ls[4] + ",1.5"
    cases["long_row"] = (join(ls), 5, "row has 103 values, expected 102")
    cases["truncated_mid_row"] = (join([*rows[:20], rows[20][:50]]), 21, "expected 102")
    ls = list(rows)
    cells = ls[14].split(",")
    cells[7] = "1.2.3"
    ls[14] = ",".join(cells)
    cases["non_numeric"] = (join(ls), 15, "non-numeric")
    ls = list(rows)
    cells = ls[30].split(",")
    cells[0] = "NaN"
    ls[30] = ",".join(cells)
    cases["nan"] = (join(ls), 31, "non-finite")
    ls = list(rows)
    ls[2] = ""
    cases["blank_line_inside"] = (join(ls), 3, "row has 1 values")
    cases["empty"] = (b"", 1, "empty file")
    cases["binary"] = (bytes(range(256)) * 10, 1, "binary")
    cases["header_line"] = (join(["x,y,z", *rows]), 1, "expected 102|non-numeric")
    return cases


CSV_CASES = [
    "short_row",
    "long_row",
    "truncated_mid_row",
    "non_numeric",
    "nan",
    "blank_line_inside",
    "empty",
    "binary",
    "header_line",
]


@pytest.mark.parametrize("case", CSV_CASES)
def test_malformed_csv(good_rows, skel_path, tmp_path, case):
    cases = _csv_cases(good_rows)
    assert sorted(cases) == sorted(CSV_CASES)
    data, line, pattern = cases[case]
    path = tmp_path / f"{case}.csv"
    path.write_bytes(data)
    with pytest.raises(MocapFormatError, match=pattern) as info:
        read_position_csv(path, skel_path)
    assert info.value.path == str(path)
    assert info.value.line == line, str(info.value)


def test_csv_needs_one_skeleton_beside_it(good_rows, tmp_path, skel_path):
    path = tmp_path / "a.csv"
    path.write_text("\n".join(good_rows) + "\n")
    with pytest.raises(MocapFormatError, match="skeleton") as info:
        read_position_csv(path)
    assert str(path) in str(info.value)
    (tmp_path / "one.skel").write_bytes(skel_path.read_bytes())
    assert read_position_csv(path).n_frames == len(good_rows)
    (tmp_path / "two.skel").write_bytes(skel_path.read_bytes())
    with pytest.raises(MocapFormatError, match="several"):
        read_position_csv(path)


# -- malformed .skel files ---------------------------------------------------------------------


def _skel_cases(text: str) -> dict[str, tuple[str, int, str]]:
    lines = text.splitlines()
    cases: dict[str, tuple[str, int, str]] = {}
    cases["missing_row"] = ("\n".join(lines[:-1]), 2, "34 names but 33 adjacency rows")
    ls = list(lines)
    ls[5] = ls[5] + ",0"
    cases["long_row"] = ("\n".join(ls), 6, "35 cells, expected 34")
    ls = list(lines)
    ls[7] = ls[7].replace("0", "x", 1)
    cases["non_numeric_cell"] = ("\n".join(ls), 8, "0 or 1")
    ls = list(lines)
    ls[7] = ls[7].replace("0", "2", 1)
    cases["cell_two"] = ("\n".join(ls), 8, "0 or 1")
    ls = list(lines)
    # give Spine1 (column 2) a second parent: Hips (row 1)
    cells = ls[1].split(",")
    cells[2] = "1"
    ls[1] = ",".join(cells)
    cases["two_parents"] = ("\n".join(ls), 4, "several parents")
    ls = list(lines)
    # make the last point the parent of Spine (a child listed before its parent)
    cells = ls[1].split(",")
    cells[1] = "0"
    ls[1] = ",".join(cells)
    cells = ls[34].split(",")
    cells[1] = "1"
    ls[34] = ",".join(cells)
    cases["child_before_parent"] = ("\n".join(ls), 3, "'Spine' comes before its parent")
    ls = list(lines)
    cells = ls[1].split(",")
    cells[1] = "0"
    ls[1] = ",".join(cells)
    cases["second_root"] = ("\n".join(ls), 3, "'Spine' has no parent")
    cases["empty"] = ("", 1, "empty")
    return cases


SKEL_CASES = [
    "missing_row",
    "long_row",
    "non_numeric_cell",
    "cell_two",
    "two_parents",
    "child_before_parent",
    "second_root",
    "empty",
]


@pytest.mark.parametrize("case", SKEL_CASES)
def test_malformed_skel(skel_path, tmp_path, case):
    cases = _skel_cases(skel_path.read_text())
    assert sorted(cases) == sorted(SKEL_CASES)
    text, line, pattern = cases[case]
    path = tmp_path / f"{case}.skel"
    path.write_text(text)
    with pytest.raises(MocapFormatError, match=pattern) as info:
        read_point_skeleton(path)
    assert info.value.path == str(path)
    assert info.value.line == line, str(info.value)


def test_binary_skel(tmp_path):
    path = tmp_path / "bin.skel"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(MocapFormatError) as info:
        read_point_skeleton(path)
    assert str(path) in str(info.value)


def test_cli_check_bad_csv_and_skel_print_one_line(good_rows, skel_path, tmp_path, capsys):
    bad_csv = tmp_path / "bad.csv"
    rows = list(good_rows)
    rows[6] = rows[6].replace(",", ",abc,", 1)
    bad_csv.write_text("\n".join(rows) + "\n")
    (tmp_path / "ECU3.skel").write_bytes(skel_path.read_bytes())
    bad_skel = tmp_path / "other" / "bad.skel"
    bad_skel.parent.mkdir()
    bad_skel.write_text("a,b\n0,1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "affectmotion.cli", "data", "check", str(bad_csv)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode != 0
    assert len(proc.stderr.splitlines()) == 1, proc.stderr
    assert f"{bad_csv}:7:" in proc.stderr
    from affectmotion.cli.main import main

    assert main(["data", "check", str(bad_skel)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f"{bad_skel}:2:" in err[0]


# -- playable output: sidecar, skeleton beside, bone lengths (issue 20) --------------------------


def _lengths(m: PointMotion) -> np.ndarray:
    from affectmotion.mocap.positions import bone_lengths

    return bone_lengths(m.positions, m.parents)[:, 1:]


def test_written_csv_carries_its_rate_and_skeleton(moda_csv, tmp_path):
    from affectmotion.mocap.files import read_motion
    from affectmotion.mocap.positions import read_sidecar, write_point_skeleton

    m = next(iter(moda_csv.values())).slice(0, 50)
    m.fps = 30.0
    out = tmp_path / "walk.csv"
    skel = write_point_skeleton(tmp_path / "walk.skel", m.names, m.parents)
    write_position_csv(out, m, skeleton=skel)
    (tmp_path / "other.skel").write_text(skel.read_text())  # two .skel beside: the sidecar's wins
    # the CSV stays in the MoDa layout: one frame per line, numbers only
    assert np.loadtxt(out, delimiter=",").shape == (50, 102)
    side = read_sidecar(out)
    assert side is not None and side.fps == 30.0 and side.frames == 50 and side.skeleton == skel
    back = read_motion(out, fps=120.0)  # a stated rate wins over a default, as BVH's does
    assert back.fps == 30.0 and back.names == m.names
    np.testing.assert_array_equal(back.parents, m.parents)
    np.testing.assert_allclose(back.positions, m.positions, atol=1e-5)
    (tmp_path / "walk.csv.json").unlink()  # without the sidecar: walk.skel (its own stem), 120
    assert read_position_csv(out).fps == 120.0 and read_position_csv(out, fps=25).fps == 25


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("{not json", "not a readable JSON sidecar"),
        ('{"fps": 30}', "not a position CSV sidecar"),
        ('{"format": "affectmotion-position-csv", "fps": "30"}', '"fps" must be a number'),
        ('{"format": "affectmotion-position-csv", "fps": 0}', "fps"),
        ('{"format": "affectmotion-position-csv", "fps": 30, "skeleton": "gone.skel"}', "gone"),
        ('{"format": "affectmotion-position-csv", "fps": 30, "frames": 7}', "has 10 frames"),
    ],
)
def test_bad_sidecars_name_the_file(good_rows, skel_path, tmp_path, text, pattern):
    csv = tmp_path / "take.csv"
    csv.write_text("\n".join(good_rows[:10]) + "\n")
    (tmp_path / "take.csv.json").write_text(text)
    (tmp_path / "take.skel").write_bytes(skel_path.read_bytes())
    with pytest.raises(MocapFormatError, match=pattern) as info:
        read_position_csv(csv)
    assert "take.csv" in str(info.value)


def test_bone_lengths_are_set_from_the_root_outwards(moda_csv):
    from affectmotion.mocap.positions import with_bone_lengths

    m = next(iter(moda_csv.values())).slice(0, 40)
    rng = np.random.default_rng(0)
    noisy = PointMotion(m.names, m.parents, m.positions + rng.normal(0, 0.3, m.positions.shape), 30)
    target = np.median(_lengths(m), axis=0)
    assert np.ptp(_lengths(noisy), axis=0).max() > 0.5
    fixed = with_bone_lengths(noisy, np.concatenate([[0.0], target]))
    np.testing.assert_allclose(_lengths(fixed), np.broadcast_to(target, (40, 33)), atol=1e-9)
    np.testing.assert_array_equal(fixed.positions[:, 0], noisy.positions[:, 0])  # root stays
    child = np.arange(1, 34)
    before = noisy.positions[:, child] - noisy.positions[:, m.parents[child]]
    after = fixed.positions[:, child] - fixed.positions[:, m.parents[child]]
    norms = np.linalg.norm(before, axis=-1) * np.linalg.norm(after, axis=-1)
    cos = (before * after).sum(-1) / norms
    assert cos.min() > 1 - 1e-12  # every bone keeps its direction


def test_generated_moda_csv_plays_with_the_recorded_bones(moda_csv, tmp_path, capsys):
    from affectmotion.cli.main import main
    from affectmotion.mocap.files import read_motion

    out = tmp_path / "x.csv"
    args = ["generate", "--model", "moda-positions", "--valence", "0.5", "--arousal", "0.5"]
    assert main([*args, "--frames", "90", "--seed", "1", "--out", str(out), "--quiet"]) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == ["x.contacts.csv", "x.csv", "x.csv.json", "x.skel"]
    m = read_motion(out)
    assert m.fps == 30.0 and m.n_frames == 90 and len(m.names) == 34
    recorded = np.median(np.concatenate([_lengths(r) for r in moda_csv.values()]), axis=0)
    L = _lengths(m)
    assert np.ptp(L, axis=0).max() < 1e-4  # no drift within the clip (was 1.9 in)
    assert np.abs(L / recorded - 1).max() < 1e-3  # the recorded lengths (was up to 40% off)
    assert main(["data", "check", str(out)]) == 0
    row = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(str(out)))
    assert row.split()[1:4] == ["csv", "90", "30"]
    # a position model cannot write BVH: an error naming what it can write, and nothing written
    assert main([*args, "--frames", "10", "--out", str(tmp_path / "y.bvh"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "y.bvh" in err and "csv" in err and "npy" in err
    assert not list(tmp_path.glob("y*"))
