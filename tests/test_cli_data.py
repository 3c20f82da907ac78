"""``affectmotion data check | corpus | roundtrip`` on the real shared files."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from affectmotion.cli.main import main
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.positions import read_position_csv
from affectmotion.mocap.resample import resample

CONSOLE = Path(sys.executable).with_name("affectmotion")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _rows(out: str) -> dict[str, list[str]]:
    """Table rows keyed by their first cell."""
    return {ln.split()[0]: ln.split() for ln in out.splitlines() if ln.strip()}


def test_check_summarises_real_files(capsys, data_root):
    paths = [
        data_root / "bandai/dataset-1/data/dataset-1_bow_sad_001.bvh",
        data_root / "bandai/dataset-2-walk/data/dataset-2_walk_youthful_010.bvh",
        data_root / "moda/bvh/AV_8Walk_Meredith_HVHA_Rep1.bvh",
        data_root / "moda/positions/AV_StraightWalk_Mered_NVLA.csv",
    ]
    code, out, err = _run(capsys, "data", "check", *map(str, paths))
    assert code == 0 and err == ""
    rows = _rows(out)
    assert rows["file"] == [
        "file",
        "kind",
        "frames",
        "fps",
        "joints",
        "channels",
        "duration_s",
        "note",
    ]
    for p in paths[:3]:
        m = read_bvh(p)
        r = rows[str(p)]
        assert r[1:7] == [
            "bvh",
            str(m.n_frames),
            f"{m.fps:g}",
            str(m.skeleton.n_joints),
            str(m.skeleton.n_channels),
            f"{m.duration:.2f}",
        ]
    csv = rows[str(paths[3])]
    assert csv[1:7] == ["csv", "1101", "120*", "34", "102", f"{1101 / 120:.2f}"]
    assert "4 ok, 0 bad" in out


def test_check_folder(capsys, data_root):
    code, out, _ = _run(capsys, "data", "check", str(data_root / "moda"))
    assert code == 0
    assert "16 ok, 0 bad" in out  # 5 BVH, 9 zones + tpose CSV, ECU3.skel
    assert _rows(out)[str(data_root / "moda/positions/ECU3.skel")][1] == "skel"


def test_check_mixed_good_and_bad(capsys, data_root, tmp_path):
    good = data_root / "moda/bvh/AV_8Walk_HVHA_Rep3.bvh"
    lines = good.read_text().splitlines()
    bad1 = tmp_path / "short.bvh"
    bad1.write_text("\n".join(lines[:-3]) + "\n")  # three rows fewer than declared
    bad2 = tmp_path / "garbage.bvh"
    bad2.write_bytes(np.random.default_rng(1).integers(0, 256, 999, dtype=np.uint8).tobytes())
    code, out, err = _run(capsys, "data", "check", str(bad1), str(good), str(bad2))
    assert code == 2
    err_lines = err.splitlines()
    assert len(err_lines) == 2
    frames_line = next(i + 1 for i, ln in enumerate(lines) if ln.startswith("Frames:"))
    assert (
        f"{bad1}:{frames_line}: header says 1011 frames but the file has 1008 rows" in err_lines[0]
    )
    assert f"{bad2}:1:" in err_lines[1]
    assert str(good) in out and str(bad1) not in out
    assert "1 ok, 2 bad" in out


def test_help_on_every_subcommand(capsys):
    for argv in (["data"], ["data", "check"], ["data", "corpus"], ["data", "roundtrip"]):
        with pytest.raises(SystemExit) as info:
            main([*argv, "--help"])
        assert info.value.code == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: affectmotion {' '.join(argv)}")
    # and through the installed console script
    proc = subprocess.run(
        [str(CONSOLE), "data", "roundtrip", "--help"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and "--fps" in proc.stdout and "--out" in proc.stdout


def _zone_table(out: str) -> dict[str, tuple[int, int]]:
    tail = out[out.rindex("zone  ") :]
    table = {}
    for ln in tail.splitlines()[1:]:
        name, clips, frames = ln.split()
        table[name] = (int(clips), int(frames))
    return table


def test_corpus_moda_positions(capsys, data_root, moda_position_frames):
    code, out, _ = _run(
        capsys, "data", "corpus", "moda-positions", "--data", str(data_root), "--fps", "120"
    )
    assert code == 0
    zones = _zone_table(out)
    expected = moda_position_frames
    assert {z: f for z, (_c, f) in zones.items() if z != "total"} == expected
    assert zones["total"] == (9, sum(expected.values()))
    rows = _rows(out)
    clip = rows["AV_StraightWalk_Mered_LVHA"]
    assert clip[1:4] == ["LVHA", "-1", "1"]


def test_corpus_bandai_walk(capsys, data_root):
    code, out, _ = _run(capsys, "data", "corpus", "bandai-walk", "--data", str(data_root))
    assert code == 0
    zones = _zone_table(out)
    assert zones["NVHA"] == (32 + 2, 6464 + 291)
    assert zones["HVHA"] == (2, 348) and zones["LVLA"] == (2, 758)
    assert zones["total"][0] == 205
    assert zones["unlabelled"][0] == 205 - sum(c for z, (c, _f) in zones.items() if len(z) == 4)
    header = out.splitlines()[0].split()
    assert header[:4] == ["clip", "zone", "valence", "arousal"] and "style" in header


def test_corpus_unknown(capsys, data_root):
    code, _out, err = _run(capsys, "data", "corpus", "bandai-jog", "--data", str(data_root))
    assert code == 2 and len(err.splitlines()) == 1 and "bandai-jog" in err


def _printed(out: str) -> dict[str, str]:
    return {ln.split(":", 1)[0].strip(): ln.split(":", 1)[1].strip() for ln in out.splitlines()}


def test_roundtrip_moda_bvh_at_30fps(capsys, data_root, tmp_path):
    src = data_root / "moda/bvh/AV_8Walk_Meredith_HVHA_Rep2.bvh"
    out_path = tmp_path / "rt.bvh"
    code, out, err = _run(
        capsys, "data", "roundtrip", str(src), "--out", str(out_path), "--fps", "30"
    )
    assert code == 0, err
    info = _printed(out)
    assert info["dimensions"].startswith("52 kept of 73")
    mx, mean = (
        float(x)
        for x in re.findall(r"(?:max|mean) ([0-9.e+-]+)", info["position error (file units)"])
    )
    assert 0 <= mean <= mx < 0.1
    written = read_bvh(out_path)
    original = resample(read_bvh(src), 30.0)
    assert written.fps == 30.0 and written.n_frames == original.n_frames
    err_now = np.linalg.norm(written.positions(True) - original.positions(True), axis=-1).max()
    assert err_now < 0.1
    assert err_now == pytest.approx(mx, rel=1e-3, abs=1e-6)


def test_roundtrip_bandai_and_csv(capsys, data_root, tmp_path):
    src = data_root / "bandai/dataset-1/data/dataset-1_walk_proud_002.bvh"
    code, out, _ = _run(capsys, "data", "roundtrip", str(src), "--out", str(tmp_path / "a.bvh"))
    assert code == 0
    n_dims = int(_printed(out)["dimensions"].split()[0])
    assert 55 <= n_dims <= 66  # 66 useful DOF, fewer where a clip leaves some still
    back = read_bvh(tmp_path / "a.bvh")
    orig = read_bvh(src)
    assert np.linalg.norm(back.positions(True) - orig.positions(True), axis=-1).max() < 0.1

    src = data_root / "moda/positions/AV_StraightWalk_Mered_HVNA.csv"
    code, out, _ = _run(capsys, "data", "roundtrip", str(src), "--out", str(tmp_path / "b.csv"))
    assert code == 0 and "(positions)" in out
    back = read_position_csv(tmp_path / "b.csv", data_root / "moda/positions/ECU3.skel")
    orig = read_position_csv(src)
    assert np.abs(back.positions - orig.positions).max() < 1e-3


def test_roundtrip_user_errors(capsys, data_root, tmp_path):
    src = data_root / "moda/bvh/AV_8Walk_HVHA_Rep1.bvh"
    code, _, err = _run(capsys, "data", "roundtrip", str(src), "--out", str(tmp_path / "x.csv"))
    assert code == 2 and len(err.splitlines()) == 1 and "x.csv" in err
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\n")
    code, _, err = _run(capsys, "data", "roundtrip", str(bad), "--out", str(tmp_path / "y.bvh"))
    assert code == 2 and len(err.splitlines()) == 1 and f"{bad}:" in err
    assert not (tmp_path / "y.bvh").exists()
    for fps in ("0", "-5", "nan", "1e12", "abc"):
        with pytest.raises(SystemExit) as info:
            main(["data", "roundtrip", str(src), "--out", str(tmp_path / "z.bvh"), "--fps", fps])
        assert info.value.code == 2
        assert "--fps" in capsys.readouterr().err


def test_check_as_a_real_process(data_root):
    good = data_root / "bandai/dataset-1/data/dataset-1_kick_normal_001.bvh"
    proc = subprocess.run(
        [str(CONSOLE), "data", "check", str(good)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and proc.stderr == ""
    assert str(good) in proc.stdout and "1 ok, 0 bad" in proc.stdout


def test_corpus_from_a_manifest(capsys, data_root, tmp_path):
    manifest = tmp_path / "mine.csv"
    manifest.write_text(
        "path,valence,arousal,mood\n"
        f"{data_root / 'bandai/dataset-1/data/dataset-1_walk_angry_002.bvh'},-0.9,0.8,cross\n"
        f"{data_root / 'moda/bvh/AV_8Walk_HVHA_Rep1.bvh'},0.7,0.9,glad\n"
    )
    code, _, err = _run(capsys, "data", "corpus", str(manifest))  # strict by default
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "mine.csv:2: file" in err and "outside the manifest's folder" in err
    code, out, _ = _run(capsys, "data", "corpus", str(manifest), "--allow-outside-paths")
    assert code == 0
    rows = _rows(out)
    assert rows["dataset-1_walk_angry_002"][1:5] == ["LVHA", "-0.9", "0.8", "cross"]
    zones = _zone_table(out)
    assert zones["HVHA"] == (1, (1196 - 1) // 4 + 1)  # resampled to 30 fps
    assert zones["total"][0] == 2
