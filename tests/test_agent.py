"""Live agents: step(valence, arousal) -> a usable pose, exactly the frames of batch generation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _generate_helpers import random_checkpoint, random_positions_checkpoint
from affectmotion.errors import ConfigError
from affectmotion.generate.agent import Agent, Crowd
from affectmotion.generate.export import generation_motions
from affectmotion.generate.sampler import generate
from affectmotion.generate.schedule import constant, transition
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import default_model_path
from affectmotion.representation.root import RootStart

GIBBS = 8


@pytest.fixture(scope="module")
def ckpt(data_root: Path):
    return random_checkpoint(data_root)


@pytest.mark.parametrize(
    "schedule",
    [constant(0.4, 0.9), transition([1, 1], [-1.5, -1.5], hold=6, frames=12)],
    ids=["constant", "ramp"],
)
@pytest.mark.parametrize("smoothing", ["causal", "none"])
def test_agent_steps_give_exactly_the_frames_of_batch_generation(ckpt, schedule, smoothing) -> None:
    T = 30
    gen = generate(ckpt, schedule, T, rng=1234, n_gibbs=GIBBS, smoothing=smoothing)
    agent = Agent(ckpt, rng=1234, n_gibbs=GIBBS, smoothing=smoothing, feet=False)
    values = schedule.values(T)
    poses = [agent.step(*values[t]) for t in range(T)]
    rows = np.stack([p.row for p in poses])
    assert np.array_equal(rows, gen.rows[0])  # bit for bit
    assert agent.zone == gen.zones[0] and agent.frame == T
    # the poses are those of the exported clip
    motion = generation_motions(ckpt, gen, feet=False)[0]
    pos = motion.positions(include_end_sites=True)
    np.testing.assert_allclose(np.stack([p.positions for p in poses]), pos, atol=1e-6)
    np.testing.assert_allclose(np.stack([p.channels for p in poses]), motion.values, atol=1e-6)


def test_a_crowd_gives_the_frames_of_batch_generation_per_agent(ckpt) -> None:
    B, T = 5, 12
    rng = np.random.default_rng(0)
    values = rng.uniform(-1.5, 1.5, size=(B, T, 2)).astype(np.float32)
    gen = generate(ckpt, values, T, count=B, rng=99, n_gibbs=GIBBS, smoothing="causal")
    crowd = Crowd(ckpt, B, rng=99, n_gibbs=GIBBS)
    rows = np.stack([crowd.step(values[:, t, 0], values[:, t, 1]).rows for t in range(T)], 1)
    assert np.array_equal(rows, gen.rows)
    assert crowd.zones == gen.zones
    # stream i of a crowd is agent i on its own (up to float rounding of batched products)
    solo = Agent(ckpt, rng=99, stream=3, n_gibbs=GIBBS)
    solo_rows = np.stack([solo.step(*values[3, t]).row for t in range(T)])
    np.testing.assert_allclose(solo_rows, rows[3], rtol=1e-4, atol=1e-4)


def test_a_pose_is_consistent_and_usable_at_once(ckpt) -> None:
    sk = ckpt.representation.skeleton_
    agent = Agent(ckpt, rng=5, n_gibbs=GIBBS, start=RootStart(heading=0.7, x=100.0, z=-50.0))
    for _ in range(10):
        pose = agent.step(0.0, 0.5)
    J = sk.n_joints
    assert pose.rotations.shape == (J, 3, 3) and pose.quaternions.shape == (J, 4)
    assert pose.channels.shape == (sk.n_channels,)
    assert pose.positions.shape == (J + len(sk.end_parents), 3)
    # rotations are rotations, quaternions are the same rotations, Euler channels too
    eye = np.einsum("jab,jcb->jac", pose.rotations, pose.rotations)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-9)
    np.testing.assert_allclose(
        Rotation.from_quat(pose.quaternions).as_matrix(), pose.rotations, atol=1e-9
    )
    np.testing.assert_allclose(
        sk.local_rotations(pose.channels[None])[0], pose.rotations, atol=1e-9
    )
    # the positions are the skeleton's forward kinematics of the channels
    fk = sk.forward_kinematics(pose.channels[None], include_end_sites=True)[0]
    np.testing.assert_allclose(pose.positions, fk, atol=1e-6)
    mover = ckpt.representation.mover_
    np.testing.assert_allclose(pose.root_position, pose.positions[mover], atol=1e-9)
    np.testing.assert_allclose(pose.root_rotation[:, 1] @ [0, 1, 0], pose.root_rotation[1, 1])
    # the trajectory starts where it was told to (within ten frames of walking)
    assert np.hypot(pose.root_position[0] - 100.0, pose.root_position[2] + 50.0) < 300.0
    assert pose.frame == 9 and np.allclose(pose.context, [0.0, 0.5])


def test_bone_lengths_of_poses_are_the_skeletons(ckpt) -> None:
    sk = ckpt.representation.skeleton_
    crowd = Crowd(ckpt, 3, rng=2, n_gibbs=GIBBS)
    for _ in range(5):
        poses = crowd.step([1.0, 0.0, -1.0], 0.5)
    parents = sk.point_parents(True)
    lengths = np.concatenate([sk.bone_lengths(), np.linalg.norm(sk.end_offsets, axis=1)])
    for i in range(len(crowd)):
        p = poses[i].positions
        got = np.linalg.norm(p[1:] - p[parents[1:]], axis=1)
        # joints with position channels (the moving root) have no fixed bone
        fixed = [
            k for k in range(1, len(parents)) if k >= sk.n_joints or not sk.position_columns(k)
        ]
        np.testing.assert_allclose(got[np.array(fixed) - 1], lengths[fixed], atol=1e-6)


def test_the_agent_keeps_its_history_and_can_be_reset(ckpt) -> None:
    agent = Agent(ckpt, rng=3, n_gibbs=GIBBS, record=True, smoothing="none")
    rows = [agent.step(-1, -1).row for _ in range(8)]
    assert agent.zone == "LVLA"
    assert np.array_equal(agent.history, np.stack(rows[-6:]))
    assert np.array_equal(agent.rows(), np.stack(rows))
    m = agent.motion()
    assert m.n_frames == 8
    agent.reset()
    pose = agent.step(1, 1)
    assert agent.zone == "HVHA" and agent.frame == 1 and pose.frame == 0
    assert np.hypot(pose.root_position[0], pose.root_position[2]) < 50.0  # back at the start


def test_agents_can_join_and_leave_a_crowd(ckpt) -> None:
    crowd = Crowd(ckpt, 2, rng=8, n_gibbs=GIBBS)
    first = [crowd.step(0, 0).rows.copy() for _ in range(3)]
    i = crowd.add(np.random.default_rng(77))
    assert i == 2 and len(crowd) == 3
    poses = crowd.step([0, 0, 1], [0, 0, 1])
    assert len(poses) == 3 and crowd.zones[2] == "HVHA"
    crowd.remove(0)
    assert len(crowd) == 2
    poses = crowd.step(0, 0)
    assert poses.rows.shape == (2, ckpt.representation.n_dims_)
    assert np.all(np.isfinite(poses.positions)) and first[0].shape[0] == 2
    crowd.remove(1)
    crowd.remove(0)
    empty = crowd.step(0, 0)  # a server with no client left still ticks
    assert len(empty) == 0 and empty.positions.shape == (0, 27, 3)


def test_position_models_give_point_poses(data_root: Path) -> None:
    ck = random_positions_checkpoint(data_root)
    sched = transition([0, 0], [1, -1], hold=3, frames=6)
    gen = generate(ck, sched, 12, rng=4, n_gibbs=GIBBS, smoothing="causal")
    agent = Agent(ck, rng=4, n_gibbs=GIBBS, feet=False)
    poses = [agent.step(*v) for v in sched.values(12)]
    assert np.array_equal(np.stack([p.row for p in poses]), gen.rows[0])
    want = generation_motions(ck, gen, feet=False)[0].positions
    np.testing.assert_allclose(np.stack([p.positions for p in poses]), want, atol=1e-6)
    assert poses[0].rotations is None and poses[0].channels is None
    np.testing.assert_allclose(poses[-1].root_position, want[-1, 0], atol=1e-6)


def test_bad_calls_are_refused(ckpt) -> None:
    agent = Agent(ckpt, rng=0, n_gibbs=GIBBS)
    with pytest.raises(ConfigError, match="2 dimensions"):
        agent.step(0.0, 0.0, 1.0)
    with pytest.raises(ConfigError, match="finite"):
        agent.step(float("nan"), 0.0)
    crowd = Crowd(ckpt, 2, rng=0, n_gibbs=GIBBS)
    with pytest.raises(ConfigError):
        crowd.step_context(np.zeros((3, 2)))
    with pytest.raises(ConfigError, match="record"):
        crowd.rows(0)
    # programming errors show a traceback, not a one-line user error
    with pytest.raises(TypeError, match="Generator"):
        crowd.add(7)  # type: ignore[arg-type]
    with pytest.raises(IndexError, match="no agent 2"):
        crowd.remove(2)
    with pytest.raises(RuntimeError, match="poses=False"):
        Crowd(ckpt, 1, rng=0, n_gibbs=GIBBS, poses=False).step(0.0, 0.0)


def test_a_sampler_and_settings_beside_it_are_refused(ckpt) -> None:
    from affectmotion.generate.sampler import Sampler

    s = Sampler.for_checkpoint(ckpt, n_gibbs=2)
    for setting in ({"n_gibbs": 5}, {"init_noise": 0.1}):
        with pytest.raises(TypeError, match=next(iter(setting))):
            Agent(ckpt, rng=1, sampler=s, **setting)
    with pytest.raises(TypeError, match="guard"):
        Crowd(ckpt, 1, rng=1, sampler=s, guard=None)
    # the sampler's own settings are used: the same frames as a crowd built with them
    a, b = Agent(ckpt, rng=3, sampler=s), Agent(ckpt, rng=3, n_gibbs=2)
    for _ in range(3):
        np.testing.assert_array_equal(a.step(0.5, 0.5).positions, b.step(0.5, 0.5).positions)


def test_a_smoothing_agent_shows_filtered_frames_but_is_conditioned_on_raw_ones() -> None:
    ckpt = load_checkpoint(default_model_path())  # the shipped model: a real gait to smooth
    T = 40
    gen = generate(ckpt, constant(0.0, 1.0), T, rng=5, smoothing="causal")
    agent = Agent(ckpt, rng=5)  # causal by default
    shown = np.stack([agent.step(0.0, 1.0).row for _ in range(T)])
    assert np.array_equal(shown, gen.rows[0])
    # what the model is conditioned on is its own raw frames, not what was shown
    assert np.array_equal(agent.history, gen.raw_rows[0, -6:])
    assert not np.allclose(shown, gen.raw_rows[0])
    jerk = lambda r: np.abs(np.diff(r, 3, axis=0)).mean()  # noqa: E731
    assert jerk(shown) < 0.7 * jerk(gen.raw_rows[0])
    with pytest.raises(ConfigError, match="cannot look ahead"):
        Agent(ckpt, rng=5, smoothing="zero-phase")
