"""BVH reading and writing on every shared file, forward kinematics checked independently, and
malformed input rejected with the file and line named."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affectmotion.errors import MocapFormatError
from affectmotion.mocap.bvh import format_bvh, parse_bvh, read_bvh, write_bvh

AXES = {
    "X": np.array([1.0, 0.0, 0.0]),
    "Y": np.array([0.0, 1.0, 0.0]),
    "Z": np.array([0.0, 0.0, 1.0]),
}


# -- every shared file -----------------------------------------------------------------------


def test_every_shared_bvh_parses(all_bvh):
    assert len(all_bvh) == 354  # 174 dataset-1 + 175 dataset-2 walk + 5 MoDa
    for path, m in all_bvh.items():
        text = path.read_text()
        declared = int(text.split("Frames:")[1].split()[0])
        assert m.n_frames == declared > 0, path
        assert m.values.shape == (declared, m.skeleton.n_channels)
        assert np.isfinite(m.values).all()
        assert m.skeleton.n_channels == sum(
            int(line.split()[1])
            for line in text.splitlines()
            if line.strip().startswith("CHANNELS")
        )
        if "bandai" in path.parts:
            assert m.fps == 30.0
            assert m.skeleton.n_joints == 22 and len(m.skeleton.end_parents) == 5
            assert m.skeleton.n_channels == 132
        else:
            assert m.fps == 120.0
            assert m.skeleton.n_joints == 23 and m.skeleton.n_channels == 72


def test_write_then_read_gives_same_channels_and_positions(all_bvh, tmp_path):
    for k, (path, m) in enumerate(all_bvh.items()):
        out = write_bvh(tmp_path / f"{k}.bvh", m)
        back = read_bvh(out)
        assert back.skeleton.same_structure(m.skeleton), path
        assert back.fps == pytest.approx(m.fps, rel=1e-9)
        assert back.n_frames == m.n_frames
        np.testing.assert_allclose(back.values, m.values, rtol=0, atol=1e-4, err_msg=str(path))
        np.testing.assert_allclose(back.skeleton.offsets, m.skeleton.offsets, atol=1e-5)
        np.testing.assert_allclose(back.skeleton.end_offsets, m.skeleton.end_offsets, atol=1e-5)
        err = np.abs(back.positions(True) - m.positions(True)).max()
        assert err < 1e-3, f"{path}: positions differ by {err} after write/read"
        out.unlink()


def test_written_file_is_the_bvh_text_and_atomic(all_bvh, tmp_path):
    m = next(iter(all_bvh.values()))
    out = tmp_path / "x.bvh"
    write_bvh(out, m)
    assert out.read_text() == format_bvh(m)
    assert [p.name for p in tmp_path.iterdir()] == ["x.bvh"]  # no temporary left behind
    bad = m.slice(0, 3)
    bad.values[1, 4] = np.nan
    with pytest.raises(MocapFormatError, match="non-finite"):
        write_bvh(tmp_path / "nan.bvh", bad)
    assert not (tmp_path / "nan.bvh").exists()


# -- forward kinematics, checked against an independent implementation ------------------------


def _independent_parse(text: str):
    """A separate, token-based BVH parser: joints as (name, parent, offset, channels)."""
    head, motion = text.split("MOTION", 1)
    tokens = head.split()
    joints: list[tuple[str, int, np.ndarray, list[str]]] = []
    ends: list[tuple[int, np.ndarray]] = []
    stack: list[int] = []
    i = 1  # skip HIERARCHY
    current_is_end = False
    while i < len(tokens):
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            joints.append((tokens[i + 1], stack[-1] if stack else -1, np.zeros(3), []))
            current_is_end = False
            i += 2
        elif t == "End":
            current_is_end = True
            i += 2
        elif t == "{":
            stack.append(-2 if current_is_end else len(joints) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            current_is_end = False
            i += 1
        elif t == "OFFSET":
            off = np.array([float(x) for x in tokens[i + 1 : i + 4]])
            if stack[-1] == -2:
                # the end site's parent is the innermost real joint on the stack
                ends.append(([s for s in stack if s >= 0][-1], off))
            else:
                joints[stack[-1]][2][:] = off
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]][3].extend(tokens[i + 2 : i + 2 + n])
            i += 2 + n
        else:
            raise AssertionError(f"unexpected token {t}")
    lines = motion.strip().splitlines()[2:]
    values = np.array([[float(x) for x in ln.split()] for ln in lines])
    return joints, ends, values


def _independent_fk(text: str, frames: list[int]) -> np.ndarray:
    """Joint then end-site world positions, composing per-axis rotations in a plain loop."""
    joints, ends, values = _independent_parse(text)
    out = []
    for f in frames:
        row = values[f]
        col = 0
        world: list[tuple[Rotation, np.ndarray]] = []
        for _name, parent, offset, chans in joints:
            local_t = offset.copy()
            local_r = Rotation.identity()
            for c in chans:
                v = row[col]
                col += 1
                if c.endswith("position"):
                    local_t["XYZ".index(c[0])] = v
                else:  # intrinsic: each later axis is applied in the already rotated frame
                    local_r = local_r * Rotation.from_rotvec(np.deg2rad(v) * AXES[c[0]])
            if parent < 0:
                world.append((local_r, local_t))
            else:
                pr, pp = world[parent]
                world.append((pr * local_r, pp + pr.apply(local_t)))
        pts = [p for _, p in world] + [world[j][0].apply(off) + world[j][1] for j, off in ends]
        out.append(np.array(pts))
    return np.array(out)


@pytest.mark.parametrize(
    "rel",
    [
        "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh",
        "bandai/dataset-1/data/dataset-1_dance-short_normal_001.bvh",
        "bandai/dataset-2-walk/data/dataset-2_walk_elderly_003.bvh",
        "moda/bvh/AV_8Walk_HVHA_Rep1.bvh",
        "moda/bvh/AV_8Walk_Meredith_HVHA_Rep2.bvh",
    ],
)
def test_forward_kinematics_matches_independent_implementation(data_root, all_bvh, rel):
    path = data_root / rel
    m = all_bvh[path]
    frames = [0, 1, m.n_frames // 3, m.n_frames // 2, m.n_frames - 1]
    ours = m.positions(include_end_sites=True)[frames]
    theirs = _independent_fk(path.read_text(), frames)
    assert ours.shape == theirs.shape
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


def test_fk_by_depth_is_bit_for_bit_the_joint_by_joint_chain(all_bvh):
    """World transforms one depth at a time (all its joints in one product) give exactly the
    numbers of the chain joint by joint (parent's world times the joint's local transform)."""
    for m in list(all_bvh.values())[::40]:
        sk = m.skeleton
        values = m.values[:50]
        rot_local, trans = sk.local_rotations(values), sk.local_translations(values)
        rot = np.empty_like(rot_local)
        pos = np.empty_like(trans)
        rot[:, 0], pos[:, 0] = rot_local[:, 0], trans[:, 0]
        for j in range(1, sk.n_joints):
            p = sk.parents[j]
            rot[:, j] = rot[:, p] @ rot_local[:, j]
            pos[:, j] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], trans[:, j])
        got_rot, got_pos = sk.world_transforms(values)
        assert np.array_equal(got_rot, rot) and np.array_equal(got_pos, pos)


def test_fk_is_plausible_walking(all_bvh):
    """Bone lengths are preserved in every frame and feet touch the ground (Y up)."""
    for path, m in list(all_bvh.items())[::25]:
        pos = m.positions(include_end_sites=True)
        parents = m.skeleton.point_parents(True)
        sk = m.skeleton
        rest = np.concatenate(
            [np.linalg.norm(sk.offsets, axis=1), np.linalg.norm(sk.end_offsets, axis=1)]
        )
        for k in range(1, len(parents)):
            p = parents[k]
            if k < sk.n_joints and sk.position_columns(k):
                t = m.values[:, sk.position_columns(k)]
                length = np.linalg.norm(t, axis=1)
            else:
                length = np.full(m.n_frames, rest[k])
            bone = np.linalg.norm(pos[:, k] - pos[:, p], axis=1)
            np.testing.assert_allclose(bone, length, atol=1e-6, err_msg=f"{path} point {k}")
        lowest = pos[..., 1].min(axis=1)  # lowest point per frame
        assert -5.0 < np.median(lowest) < 15.0, (
            f"{path}: feet not near the ground ({np.median(lowest)})"
        )
        head = pos[:, sk.names.index("Head"), 1]
        assert np.median(head) > np.median(lowest) + 40.0


# -- malformed input --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_text(data_root) -> str:
    """A small real Bandai file as text."""
    return (data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh").read_text()


def _lines(text: str) -> list[str]:
    return text.splitlines()


def _line_of(lines: list[str], prefix: str, nth: int = 0) -> int:
    """1-based number of the nth line starting (after whitespace) with prefix."""
    hits = [i + 1 for i, ln in enumerate(lines) if ln.strip().startswith(prefix)]
    return hits[nth]


def _first_data_line(lines: list[str]) -> int:
    return _line_of(lines, "Frame Time:") + 1


def _bad_cases(text: str) -> dict[str, tuple[bytes, int, str]]:
    """name -> (file bytes, expected 1-based line, regex the message must match)."""
    lines = _lines(text)
    first = _first_data_line(lines)  # 1-based line of frame 0
    n_frames = int(text.split("Frames:")[1].split()[0])
    cases: dict[str, tuple[bytes, int, str]] = {}

    def join(ls: list[str]) -> bytes:
        return ("\n".join(ls) + "\n").encode()

    cut = _line_of(lines, "JOINT", 5)
    cases["truncated_hierarchy"] = (join(lines[:cut]), cut, "missing MOTION")
    half = lines[: first - 1 + n_frames // 2]
    half.append(lines[first - 1 + n_frames // 2][:40])  # and half a row
    cases["truncated_motion"] = (join(half), first - 2, rf"header says {n_frames} frames")
    for name, k, edit in [
        ("row_too_short", 10, lambda r: " ".join(r.split()[:-1])),
        ("row_too_long", 11, lambda r: r + " 1.0"),
        ("non_numeric", 12, lambda r: r.replace(r.split()[7], "abc", 1)),
        ("nan_value", 13, lambda r: r.replace(r.split()[8], "nan", 1)),
        ("inf_value", 14, lambda r: r.replace(r.split()[9], "-inf", 1)),
    ]:
        ls = list(lines)
        ls[first - 1 + k] = edit(ls[first - 1 + k])
        pattern = {
            "row_too_short": "frame 10 has 131 values, expected 132",
            "row_too_long": "frame 11 has 133 values, expected 132",
            "non_numeric": "non-numeric",
            "nan_value": "non-finite",
            "inf_value": "non-finite",
        }[name]
        cases[name] = (join(ls), first + k, pattern)
    motion = _line_of(lines, "MOTION")
    cases["no_motion_section"] = (join(lines[: motion - 1]), motion - 1, "missing MOTION")
    cases["motion_keyword_missing"] = (
        join(lines[: motion - 1] + lines[motion:]),
        motion,
        "unexpected 'Frames:'",
    )
    ls = list(lines)
    dup = _line_of(lines, "JOINT", 3)
    ls[dup - 1] = ls[dup - 1].split("JOINT")[0] + "JOINT Spine"
    cases["duplicate_joint"] = (join(ls), dup, "duplicate joint name 'Spine'")
    ls = list(lines)
    fl = _line_of(lines, "Frames:")
    ls[fl - 1] = f"Frames: {n_frames + 1}"
    cases["frame_count_too_big"] = (join(ls), fl, f"header says {n_frames + 1} frames")
    ls[fl - 1] = f"Frames: {n_frames - 1}"
    cases["frame_count_too_small"] = (join(ls), fl, f"header says {n_frames - 1} frames")
    ls[fl - 1] = "Frames: many"
    cases["frame_count_not_a_number"] = (join(ls), fl, "bad frame count")
    ls = list(lines)
    ls[fl] = "Frame Time: 0"
    cases["zero_frame_time"] = (join(ls), fl + 1, r"frame time 0 s is outside \[0.0001, 10\] s")
    ls = list(lines)
    ch = _line_of(lines, "CHANNELS", 2)
    ls[ch - 1] = ls[ch - 1].replace("CHANNELS 6", "CHANNELS 5")
    cases["channels_count_mismatch"] = (join(ls), ch, "CHANNELS says 5")
    ls = list(lines)
    ls[ch - 1] = ls[ch - 1].replace("Zrotation", "Wrotation")
    cases["bad_channel_name"] = (join(ls), ch, "bad channel names")
    ls = list(lines)
    ls[ch - 1] = ls[ch - 1].replace("CHANNELS 6 Xposition Yposition", "CHANNELS 5 Xposition")
    cases["partial_position_channels"] = (join(ls), ch, "all three position channels")
    ls = list(lines)
    off = _line_of(lines, "OFFSET", 3)
    ls[off - 1] = ls[off - 1].replace("OFFSET", "OFFSET x")
    cases["offset_non_numeric"] = (join(ls), off, "OFFSET")
    ls = list(lines)
    close = max(i + 1 for i, ln in enumerate(lines[: motion - 1]) if ln.strip() == "}")
    del ls[close - 1]
    cases["unbalanced_braces"] = (join(ls), motion - 1, "MOTION before the hierarchy is closed")
    cases["empty"] = (b"", 1, "empty file")
    cases["whitespace_only"] = (b"\n  \n\t\n", 1, "empty file")
    rng = np.random.default_rng(0)
    cases["binary_garbage"] = (rng.integers(0, 256, 5000, dtype=np.uint8).tobytes(), 1, "binary")
    high = rng.integers(128, 256, 5000, dtype=np.uint8).tobytes()
    cases["high_bytes_no_nul"] = (high, 1, "HIERARCHY")
    cases["not_bvh_text"] = (b"hello world\nthis is not mocap\n", 1, "HIERARCHY")
    return cases


BAD_NAMES = [
    "truncated_hierarchy",
    "truncated_motion",
    "row_too_short",
    "row_too_long",
    "non_numeric",
    "nan_value",
    "inf_value",
    "no_motion_section",
    "motion_keyword_missing",
    "duplicate_joint",
    "frame_count_too_big",
    "frame_count_too_small",
    "frame_count_not_a_number",
    "zero_frame_time",
    "channels_count_mismatch",
    "bad_channel_name",
    "partial_position_channels",
    "offset_non_numeric",
    "unbalanced_braces",
    "empty",
    "whitespace_only",
    "binary_garbage",
    "high_bytes_no_nul",
    "not_bvh_text",
]


@pytest.fixture(scope="module")
def bad_cases(good_text):
    cases = _bad_cases(good_text)
    assert sorted(cases) == sorted(BAD_NAMES)
    return cases


@pytest.mark.parametrize("case", BAD_NAMES)
def test_malformed_bvh_raises_with_file_and_line(bad_cases, tmp_path, case):
    data, line, pattern = bad_cases[case]
    path = tmp_path / f"{case}.bvh"
    path.write_bytes(data)
    with pytest.raises(MocapFormatError, match=pattern) as info:
        read_bvh(path)
    err = info.value
    assert err.path == str(path)
    assert err.line == line, f"{case}: reported line {err.line}, expected {line}: {err}"
    assert str(err).startswith(f"{path}:{line}: ")


def test_crlf_and_byte_order_mark_are_accepted(good_text, tmp_path):
    ref = parse_bvh(good_text)
    for name, data in [
        ("crlf", good_text.replace("\n", "\r\n").encode()),
        ("bom", b"\xef\xbb\xbf" + good_text.encode()),
    ]:
        path = tmp_path / f"{name}.bvh"
        path.write_bytes(data)
        np.testing.assert_array_equal(read_bvh(path).values, ref.values)


def test_missing_file_is_a_format_error(tmp_path):
    with pytest.raises(MocapFormatError, match="cannot read") as info:
        read_bvh(tmp_path / "nope.bvh")
    assert "nope.bvh" in str(info.value)


def test_parse_without_path_still_names_input(good_text):
    with pytest.raises(MocapFormatError, match=r"^<input>:1: empty file"):
        parse_bvh("")
    m = parse_bvh(good_text)
    assert m.n_frames > 0 and m.source is None


def _huge_claim(text: str, claim: str) -> bytes:
    lines = _lines(text)
    fl = _line_of(lines, "Frames:")
    lines[fl - 1] = f"Frames: {claim}"
    return ("\n".join(lines) + "\n").encode()


@pytest.mark.parametrize("claim", ["1000000000000", "1" + "0" * 40])
def test_huge_frame_count_is_rejected_quickly(good_text, tmp_path, claim):
    path = tmp_path / "huge.bvh"
    path.write_bytes(_huge_claim(good_text, claim))
    t0 = time.perf_counter()
    with pytest.raises(MocapFormatError, match=f"header says {claim} frames") as info:
        read_bvh(path)
    assert time.perf_counter() - t0 < 5.0
    assert info.value.line == _line_of(_lines(good_text), "Frames:")


# -- the CLI on bad files: one line on stderr, non-zero exit -----------------------------------


def _cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "affectmotion.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize("case", ["truncated_motion", "nan_value", "binary_garbage"])
def test_cli_check_bad_bvh_prints_one_line(bad_cases, tmp_path, case):
    data, line, _pattern = bad_cases[case]
    path = tmp_path / f"{case}.bvh"
    path.write_bytes(data)
    proc = _cli("data", "check", str(path))
    assert proc.returncode != 0
    err_lines = proc.stderr.splitlines()
    assert len(err_lines) == 1, proc.stderr
    assert f"{path}:{line}:" in err_lines[0]
    assert "Traceback" not in proc.stderr


def test_cli_check_huge_claim_does_not_hang(good_text, tmp_path):
    path = tmp_path / "huge.bvh"
    path.write_bytes(_huge_claim(good_text, "1000000000000"))
    proc = _cli("data", "check", str(path), timeout=60)
    assert proc.returncode != 0
    assert len(proc.stderr.splitlines()) == 1
    assert "1000000000000" in proc.stderr


@pytest.mark.parametrize("case", ["row_too_short", "duplicate_joint", "empty", "non_numeric"])
def test_cli_main_bad_bvh_prints_one_line(bad_cases, tmp_path, capsys, case):
    """The same through the CLI entry point in this process (cheaper than a process each)."""
    from affectmotion.cli.main import main

    data, line, _pattern = bad_cases[case]
    path = tmp_path / f"{case}.bvh"
    path.write_bytes(data)
    assert main(["data", "check", str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f"{path}:{line}:" in err[0]


def test_cli_missing_file(tmp_path: Path, capsys):
    from affectmotion.cli.main import main

    assert main(["data", "check", str(tmp_path / "missing.bvh")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "missing.bvh" in err[0]
