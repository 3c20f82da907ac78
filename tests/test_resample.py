"""Resampling treats rotations as rotations: integer ratios keep frames exactly, other ratios
slerp each joint's rotation (checked against scipy's Slerp) and write flip-free Euler angles."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from affectmotion.errors import ConfigError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.resample import resample
from affectmotion.mocap.skeleton import Motion


@pytest.fixture(scope="module")
def moda(all_bvh, moda_bvh_paths) -> list[Motion]:
    return [all_bvh[p] for p in moda_bvh_paths]


@pytest.fixture(scope="module")
def bandai(all_bvh, data_root) -> Motion:
    return all_bvh[data_root / "bandai/dataset-1/data/dataset-1_walk_angry_001.bvh"]


def _rotation_columns(m: Motion) -> list[int]:
    return [c for j in range(m.skeleton.n_joints) for c in m.skeleton.rotation_columns(j)]


def test_integer_ratio_keeps_every_kth_frame_exactly(moda):
    for m in moda:
        out = resample(m, 30.0)
        assert out.fps == 30.0 and out.skeleton is m.skeleton
        np.testing.assert_array_equal(out.values, m.values[::4])
        assert out.n_frames == (m.n_frames - 1) // 4 + 1
        assert out.name == m.name
    same = resample(moda[0], 120.0)
    assert same is moda[0]


def _slerp_reference(m: Motion, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Independent expectation: scipy Slerp of each joint's rotation at the output times, and
    linearly interpolated position channels. Returns ``(local rotations (F, J, 3, 3), values)``."""
    sk = m.skeleton
    t_in = np.arange(m.n_frames) / m.fps
    n_out = int(np.floor((m.n_frames - 1) * fps / m.fps + 1e-9)) + 1
    t_out = np.arange(n_out) / fps
    rots = np.tile(np.eye(3), (n_out, sk.n_joints, 1, 1))
    for j in range(sk.n_joints):
        order = sk.rotation_order(j)
        if order:
            r = Rotation.from_euler(order, m.values[:, sk.rotation_columns(j)], degrees=True)
            rots[:, j] = Slerp(t_in, r)(t_out).as_matrix()
    vals = np.stack([np.interp(t_out, t_in, m.values[:, c]) for c in range(m.values.shape[1])], 1)
    return rots, vals


@pytest.mark.parametrize("which, fps", [("bandai", 24.0), ("bandai", 45.0), ("moda", 50.0)])
def test_non_integer_ratio_slerps_rotations(which, fps, bandai, moda):
    m = bandai if which == "bandai" else moda[1]
    out = resample(m, fps)
    assert out.fps == fps
    ref_rot, ref_vals = _slerp_reference(m, fps)
    assert out.n_frames == len(ref_rot)
    got = out.skeleton.local_rotations(out.values)
    # angle between our rotation and scipy's slerp, per frame and joint
    rel = np.einsum("fjki,fjkl->fjil", got, ref_rot)
    cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    assert np.degrees(np.arccos(cos)).max() < 1e-5
    pos_cols = [c for j in range(m.skeleton.n_joints) for c in m.skeleton.position_columns(j)]
    np.testing.assert_allclose(out.values[:, pos_cols], ref_vals[:, pos_cols], atol=1e-9)
    # Euler channels stay continuous: no 360-degree (or twin) jumps between frames
    rot_cols = _rotation_columns(m)
    step = np.abs(np.diff(out.values[:, rot_cols], axis=0))
    src_step = np.abs(np.diff(m.values[:, rot_cols], axis=0))
    assert step.max() < max(30.0, 1.5 * src_step.max()), step.max()


def test_resampled_joint_positions_lie_between_neighbours(bandai):
    """Joints at an in-between time are near the two original frames that bracket it."""
    out = resample(bandai, 24.0)
    src = bandai.positions(True)
    got = out.positions(True)
    t = np.arange(out.n_frames) * bandai.fps / out.fps
    i0 = np.floor(t).astype(int)
    i1 = np.minimum(i0 + 1, bandai.n_frames - 1)
    w = t - i0
    a, b = src[i0], src[i1]
    gap = np.linalg.norm(b - a, axis=-1)
    d0, d1 = np.linalg.norm(got - a, axis=-1), np.linalg.norm(got - b, axis=-1)
    # Slerping each joint's rotation moves a point along arcs of the chain, not on the chord,
    # so the bounds have a little slack (cm): near one of the two neighbours ...
    assert (np.minimum(d0, d1) <= gap + 0.5).all()
    # ... and near their linear blend, by a fraction of how far the point moved
    blend = (1 - w)[:, None, None] * a + w[:, None, None] * b
    dev = np.linalg.norm(got - blend, axis=-1)
    assert (dev <= 0.25 * gap + 0.5).all(), (dev - 0.25 * gap).max()
    exact = w < 1e-9
    assert exact.sum() >= out.n_frames // 4  # every 4th output frame falls on a source frame
    np.testing.assert_allclose(got[exact], src[i0[exact]], atol=1e-6)


def test_up_then_down_returns_the_original(bandai, moda):
    for m, up in [(bandai, 60.0), (moda[3], 240.0)]:
        back = resample(resample(m, up), m.fps)
        assert back.n_frames == m.n_frames
        np.testing.assert_allclose(back.positions(True), m.positions(True), atol=1e-6)
        # Euler values equal the originals up to whole turns
        cols = _rotation_columns(m)
        diff = (back.values[:, cols] - m.values[:, cols] + 180.0) % 360.0 - 180.0
        assert np.abs(diff).max() < 1e-6


def test_rotation_through_the_euler_singularity_stays_continuous():
    """A joint whose middle Euler angle passes 90 degrees: scipy's Euler output would jump by 180
    in the other two angles; the resampled channels do not, and the rotations stay right."""
    from affectmotion.mocap.skeleton import Skeleton

    sk = Skeleton(
        names=["root", "arm"],
        parents=np.array([-1, 0]),
        offsets=np.array([[0.0, 0, 0], [0, 10, 0]]),
        channels=[
            ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
            ("Zrotation", "Xrotation", "Yrotation"),
        ],
        end_parents=np.array([1]),
        end_offsets=np.array([[0.0, 5, 0]]),
    )
    n = 61
    angles = np.zeros((n, 9))
    angles[:, 7] = np.linspace(0, 170, n)  # arm's X rotation sweeps through 90
    angles[:, 6] = 20.0
    angles[:, 8] = np.linspace(-30, 30, n)
    m = Motion(sk, angles, 30.0)
    out = resample(m, 25.0)
    step = np.abs(np.diff(out.values, axis=0))
    assert step.max() < 10.0, step.max()
    ref_rot, _ = _slerp_reference(m, 25.0)
    np.testing.assert_allclose(out.skeleton.local_rotations(out.values), ref_rot, atol=1e-7)


def test_point_motions_resample_linearly(moda_csv):
    m = next(iter(moda_csv.values()))
    quarter = resample(m, 30.0)
    assert isinstance(quarter, PointMotion)
    np.testing.assert_array_equal(quarter.positions, m.positions[::4])
    odd = resample(m, 50.0)
    t_in = np.arange(m.n_frames) / m.fps
    t_out = np.arange(odd.n_frames) / 50.0
    assert t_out[-1] <= t_in[-1] + 1e-9 and t_in[-1] - t_out[-1] < 1 / 50.0
    ref = np.interp(t_out, t_in, m.positions[:, 5, 1])
    np.testing.assert_allclose(odd.positions[:, 5, 1], ref, atol=1e-9)
    assert odd.names == m.names and (odd.parents == m.parents).all()


def test_a_phase_starts_the_kept_frames_later(moda):
    moda = moda[0]
    out = resample(moda, moda.fps / 4, phase=3)
    np.testing.assert_array_equal(out.values, moda.values[3::4])
    assert resample(moda, None) is moda
    with pytest.raises(ConfigError, match="phase 4"):
        resample(moda, moda.fps / 4, phase=4)
    with pytest.raises(ConfigError, match="integer ratio"):
        resample(moda, moda.fps / 2.5, phase=1)


@pytest.mark.parametrize("bad", [0.0, -30.0, float("nan"), float("inf")])
def test_bad_target_fps(bandai, bad):
    with pytest.raises(ConfigError, match="fps"):
        resample(bandai, bad)


# -- the batched rotation helpers resampling and FK rest on, against scipy ---------------------


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YZX", "ZYX", "ZXZ", "YXY"])
def test_batched_euler_conversions_match_scipy(order):
    from affectmotion.mocap.rotations import euler_matrices, euler_quaternions

    angles = np.random.default_rng(7).uniform(-400, 400, (40, 6, 3))
    ref = Rotation.from_euler(order, angles.reshape(-1, 3), degrees=True)
    np.testing.assert_allclose(
        euler_matrices(order, angles), ref.as_matrix().reshape(40, 6, 3, 3), atol=1e-12
    )
    q = euler_quaternions(order, angles).reshape(-1, 4)
    dots = np.abs(np.einsum("fi,fi->f", q, ref.as_quat()))  # same rotation: q = +-q_ref
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)
