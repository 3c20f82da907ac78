"""Motion measurements (mocap.kinematics): headings about +Y, the hip line of a point cloud, the
moving root, a body frame that ignores where and which way the figure walks, and speeds in units
per second, on synthetic figures with known answers and on a real Bandai walk."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affectmotion.errors import ConfigError
from affectmotion.mocap import kinematics as K
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.positions import PointMotion

NAMES = ["Hips", "LeftUpLeg", "RightUpLeg", "Head"]
PARENTS = [-1, 0, 0, 0]
#: a figure facing +Z at the origin (forward = up x (left hip - right hip): the left hip at -X)
BODY = np.array([[0.0, 90.0, 0.0], [-10.0, 85.0, 0.0], [10.0, 85.0, 0.0], [0.0, 160.0, 5.0]])


def walker(speed: float, heading: float, fps: float = 30.0, frames: int = 61) -> PointMotion:
    """The figure walking straight at ``speed`` units/s, facing (and going) ``heading``."""
    yaw = K.yaw_matrices(np.array([heading]))[0]
    t = np.arange(frames) / fps
    track = speed * t[:, None] * (yaw @ [0.0, 0.0, 1.0])
    pos = (BODY @ yaw.T)[None] + track[:, None] + [3.0, 0.0, -7.0]
    return PointMotion(NAMES, np.array(PARENTS), pos, fps, "walker")


@pytest.fixture(scope="module")
def bandai_walk(data_root):
    return read_bvh(data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh")


def test_yaw_matrices_turn_about_up_and_their_heading_reads_back() -> None:
    psi = np.linspace(-3.0, 3.0, 13)
    m = K.yaw_matrices(psi)
    want = Rotation.from_rotvec(psi[:, None] * [0.0, 1.0, 0.0]).as_matrix()
    np.testing.assert_allclose(m, want, atol=1e-12)
    np.testing.assert_allclose(
        m @ [0.0, 0.0, 1.0], np.stack([np.sin(psi), 0 * psi, np.cos(psi)], 1)
    )

    def turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # the angle from b to a, wrapped
        return np.angle(np.exp(1j * (a - b)))

    np.testing.assert_allclose(turn(K.heading_of_rotations(m), psi), 0.0, atol=1e-12)
    # a tilt does not change the heading much
    tilt = Rotation.from_rotvec([0.2, 0.0, -0.1]).as_matrix()
    np.testing.assert_allclose(turn(K.heading_of_rotations(m @ tilt), psi), 0.0, atol=0.02)


def test_the_hip_pair_and_the_heading_of_a_point_cloud() -> None:
    assert K.find_hip_pair(NAMES) == (1, 2)
    assert K.find_hip_pair(["Hips", "UpperLeg_R", "UpperLeg_L"]) == (2, 1)
    with pytest.raises(ConfigError, match="hips"):
        K.find_hip_pair(["Hips", "Head"])
    for heading in (0.0, 0.7, -2.5):
        m = walker(50.0, heading)
        psi = K.point_heading(m.positions, (1, 2))
        np.testing.assert_allclose(psi, heading, atol=1e-12)
    # a figure turning through a half turn: the heading is unwrapped, not folded into (-pi, pi]
    turns = np.linspace(0.0, 5.0, 40)
    pos = np.stack([BODY @ K.yaw_matrices(np.array([a]))[0].T for a in turns])
    np.testing.assert_allclose(K.point_heading(pos, (1, 2)), turns, atol=1e-12)


def test_speeds_of_a_figure_walking_straight() -> None:
    for heading in (0.0, 1.2):
        m = walker(120.0, heading)
        np.testing.assert_allclose(K.walking_speed(m), 120.0, rtol=1e-9)
        np.testing.assert_allclose(K.joint_speed(m), 0.0, atol=1e-9)  # a rigid body
        np.testing.assert_allclose(K.frame_change(m), 0.0, atol=1e-9)
        assert K.root_joint(m) == 0


def test_the_body_frame_ignores_where_and_which_way_the_figure_walks() -> None:
    a, b = walker(80.0, 0.0), walker(80.0, 2.0)
    body_a, ground_a = K.body_frame(a)
    body_b, ground_b = K.body_frame(b)
    np.testing.assert_allclose(body_a, body_b, atol=1e-9)
    # the body frame is the figure at the origin facing +Z (the root keeps its height)
    np.testing.assert_allclose(body_a[0], BODY, atol=1e-9)
    np.testing.assert_allclose(ground_a[0], [3.0, -7.0])
    assert not np.allclose(ground_a, ground_b)


def test_the_moving_root_and_the_body_of_a_bvh_walk(bandai_walk) -> None:
    sk = bandai_walk.skeleton
    root = K.root_joint(bandai_walk)
    assert sk.names[root] == "Hips"  # joint_Root, above it, stays put
    pos, psi, r = K.body_points(bandai_walk)
    assert pos.shape[1] == len(sk.point_names(True)) - 1  # every point but joint_Root
    np.testing.assert_allclose(pos[:, r], sk.forward_kinematics(bandai_walk.values)[:, root])
    speed = K.walking_speed(bandai_walk)
    assert speed.shape == (bandai_walk.n_frames - 1,) and 50 < np.median(speed) < 300  # cm/s
    assert psi.shape == (bandai_walk.n_frames,) and np.abs(np.diff(psi)).max() < 0.5


def test_end_sites_follow_their_joints(bandai_walk) -> None:
    sk = bandai_walk.skeleton
    rot, pos = sk.world_transforms(bandai_walk.values[:5])
    got = K.with_end_sites(sk, rot, pos)
    want = sk.forward_kinematics(bandai_walk.values[:5], include_end_sites=True)
    np.testing.assert_allclose(got, want, atol=1e-12)
