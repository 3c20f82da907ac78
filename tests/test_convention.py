"""The standard BVH layout: translation on the root only, the same figure, and back again."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from affectmotion.errors import MocapFormatError
from affectmotion.mocap.bvh import format_bvh, parse_bvh, read_bvh
from affectmotion.mocap.convention import (
    CONSTANT_TOLERANCE,
    apply_layout,
    is_standard,
    on_skeleton,
    standard_layout,
)
from affectmotion.mocap.skeleton import Motion


@pytest.fixture(scope="module")
def sample(data_root: Path) -> list[Path]:
    """Every 12th shared BVH file, the Bandai walk whose joint_Root moves, and MoDa BVH."""
    paths = sorted(data_root.rglob("*.bvh"))
    extra = [data_root / "bandai/dataset-1/data/dataset-1_walk_normal_002.bvh"]
    extra += sorted((data_root / "moda" / "bvh").glob("*.bvh"))[:2]
    return sorted(set(paths[::12] + extra))


def _root_re_placed(m: Motion) -> bool:
    return m.skeleton.names[0] == "joint_Root"  # Bandai: the motion is carried by Hips


def test_the_recordings_keep_their_figure_in_the_standard_layout(sample) -> None:
    worst = 0.0
    for path in sample:
        m = read_bvh(path)
        s = standard_layout(m)
        sk = s.skeleton
        assert is_standard(sk) and not is_standard(m.skeleton)
        assert sk.names == m.skeleton.names and np.array_equal(sk.parents, m.skeleton.parents)
        assert np.all(sk.offsets[0] == 0.0) and s.fps == m.fps and s.n_frames == m.n_frames
        # written and read back, every joint but a re-placed root is where the recording puts
        # it; the local rotations are the same Euler angles
        back = parse_bvh(format_bvh(s))
        keep = slice(1, None) if _root_re_placed(m) else slice(None)
        for got in (s.positions(True), back.positions(True)):
            err = np.linalg.norm(got[:, keep] - m.positions(True)[:, keep], axis=-1).max()
            worst = max(worst, float(err))
        mover = sk.index("Hips") if _root_re_placed(m) else 0  # its rotation changes
        for j in range(1, sk.n_joints):
            if j == mover:
                continue
            np.testing.assert_array_equal(
                s.values[:, sk.rotation_columns(j)], m.values[:, m.skeleton.rotation_columns(j)]
            )
    assert worst < 1e-4, worst  # measured: 2.8e-6 cm (the 6-decimal text)


def test_bandai_root_sits_on_the_ground_under_the_hips(data_root: Path) -> None:
    m = read_bvh(data_root / "bandai/dataset-1/data/dataset-1_bow_active_001.bvh")
    rest = m.skeleton.offsets[1]
    assert rest[2] < -400.0  # the OFFSET three.js adds to the Hips channels: z -452 cm
    s = standard_layout(m)
    hips = s.skeleton.index("Hips")
    np.testing.assert_allclose(s.skeleton.offsets[hips], [0.0, rest[1], 0.0])
    pos = s.positions()
    up = np.broadcast_to([0.0, rest[1], 0.0], (len(pos), 3))
    np.testing.assert_allclose(pos[:, hips] - pos[:, 0], up, atol=1e-9)
    assert abs(pos[0, 0, 1]) < 5.0 and np.hypot(pos[0, 0, 0], pos[0, 0, 2]) < 20.0


def test_the_standard_layout_is_idempotent_and_goes_back(sample) -> None:
    for path in sample[:6]:
        m = read_bvh(path)
        s = standard_layout(m)
        again = standard_layout(s)
        assert again.skeleton.channels == s.skeleton.channels
        np.testing.assert_allclose(again.skeleton.offsets, s.skeleton.offsets)
        np.testing.assert_allclose(again.values, s.values, atol=1e-9)
        back = on_skeleton(s, m.skeleton)
        assert back.skeleton.same_structure(m.skeleton)
        keep = slice(1, None) if _root_re_placed(m) else slice(None)
        err = np.abs(back.positions(True)[:, keep] - m.positions(True)[:, keep]).max()
        assert err < 1e-6
    assert apply_layout(m, "source") is m
    with pytest.raises(ValueError, match="standard, source"):
        apply_layout(m, "fbx")


def test_motion_on_two_branches_cannot_be_standard(data_root: Path) -> None:
    m = read_bvh(data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh")
    sk = m.skeleton
    values = m.values.copy()
    col = sk.position_columns(sk.index("LowerLeg_R"))[0]
    values[:, col] += np.sin(np.arange(m.n_frames) / 5.0)  # a leg bone that stretches
    bad = Motion(sk, values, m.fps, m.name, m.source)
    with pytest.raises(MocapFormatError, match=r"LowerLeg_R.*Hips.*other branches.*source"):
        standard_layout(bad)
    # a wobble below the tolerance is folded into the OFFSET
    values[:, col] = m.values[:, col] + CONSTANT_TOLERANCE / 4 * np.sin(np.arange(m.n_frames))
    s = standard_layout(Motion(sk, values, m.fps, m.name, m.source))
    assert is_standard(s.skeleton)
