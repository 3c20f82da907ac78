"""Movement types and steering for a whole crowd (``Crowd.step(..., movement=, turn=,
target=)``): one code path with ``Agent.step``, the frames of batch generation for a type held
from the start, the turn added on top of the model's own frames, per-agent commands, and the
errors for bad commands. Real shipped models throughout."""

from __future__ import annotations

import numpy as np
import pytest

from affectmotion.corpus.movement import movement_types, unit_name
from affectmotion.errors import ConfigError
from affectmotion.generate import Agent, generate
from affectmotion.generate.agent import Crowd
from affectmotion.generate.schedule import movement_cuts
from affectmotion.generate.steering import PathFollower, figure_eight, path_distance
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import model_path

FPS = 30


@pytest.fixture(scope="module")
def ckpt():
    return load_checkpoint(model_path("bandai-locomotion"))


@pytest.mark.parametrize("movement", ["run", "walk-left"])
def test_a_type_named_from_the_start_gives_the_frames_of_batch_generation(ckpt, movement) -> None:
    T = 45
    sched = movement_cuts(ckpt, 0.5, -0.5, [(0, movement)])
    gen = generate(ckpt, sched, T, rng=4, smoothing="causal")
    agent = Agent(ckpt, rng=4, feet=False)
    rows = np.stack([agent.step(0.5, -0.5, movement=movement).row for _ in range(T)])
    assert np.array_equal(rows, gen.rows[0])  # bit for bit: no switch, no blend
    crowd = Crowd(ckpt, 2, rng=4, feet=False)  # the same in a crowd, one name for all
    got = np.stack([crowd.step(0.5, -0.5, movement=movement).rows for _ in range(T)], axis=1)
    gen2 = generate(ckpt, sched, T, count=2, rng=4, smoothing="causal")
    assert np.array_equal(got, gen2.rows)


def test_a_turn_turns_the_model_frames_without_changing_them(ckpt) -> None:
    T, rate = 60, 40.0
    plain, turned = Crowd(ckpt, 1, rng=9), Crowd(ckpt, 1, rng=9)
    a = [plain.step(0.0, 0.0) for _ in range(T)]
    b = [turned.step(0.0, 0.0, turn=rate) for _ in range(T)]
    assert all(np.array_equal(x.rows, y.rows) for x, y in zip(a, b, strict=True))
    # the heading gains rate/fps a frame from the second frame on; the steps keep their length
    gain = b[-1].heading[0] - a[-1].heading[0]
    assert gain == pytest.approx(np.radians(rate) * (T - 1) / FPS, abs=1e-9)
    steps = [np.linalg.norm(np.diff([p.root_position[0, [0, 2]] for p in q], axis=0), axis=1)
             for q in (a, b)]  # fmt: skip
    np.testing.assert_allclose(steps[1], steps[0], atol=1e-6)
    # the whole figure turns about its root: its shape is the same
    rel = [q[-1].positions[0] - q[-1].root_position[0] for q in (a, b)]
    np.testing.assert_allclose(np.linalg.norm(rel[1], axis=1), np.linalg.norm(rel[0], axis=1),
                               atol=1e-6)  # fmt: skip


def test_each_agent_of_a_crowd_follows_its_own_commands(ckpt) -> None:
    """Agent i of a crowd given per-agent movements, turns and targets is the Agent of
    stream i given the same (up to the float rounding of batched products)."""
    T = 40
    follower = [PathFollower(figure_eight(300.0), loop=True) for _ in range(2)]
    moves = lambda t: ["walk" if t < 20 else "run", None, "walk-back", None]  # noqa: E731
    crowd = Crowd(ckpt, 4, rng=21)
    solo = [Agent(ckpt, rng=21, stream=i) for i in range(4)]
    where = np.zeros((2, 2))
    for t in range(T):
        target = [follower[0].target(where[0]), None, None, follower[1].target(where[1])]
        turn = [None, 30.0, -20.0, None]
        poses = crowd.step([1.0, 0.0, -1.0, 0.0], [0.0, 1.0, -1.0, 0.0], movement=moves(t),
                           turn=turn, target=target)  # fmt: skip
        where = poses.root_position[[0, 3]][:, [0, 2]]
        for i, agent in enumerate(solo):
            p = agent.step(poses.context[i, 0], poses.context[i, 1], movement=moves(t)[i],
                           turn=turn[i], target=target[i])  # fmt: skip
            np.testing.assert_allclose(p.row, poses.rows[i], rtol=1e-3, atol=1e-3)
            np.testing.assert_allclose(p.positions, poses.positions[i], atol=0.05)
            assert p.heading == pytest.approx(poses.heading[i], abs=1e-4)
    col = {m: ckpt.context.names.index(unit_name(m)) for m in movement_types(ckpt.context)}
    assert poses.context[0, col["run"]] == 1 and poses.context[2, col["walk-back"]] == 1
    # a target alone (agent 3) names walk, on the path; a turn alone names nothing
    assert poses.context[3, col["walk"]] == 1 and poses.context[1, col["walk"]] == 1
    assert crowd.steering.on.tolist() == [True, True, True, True]


def test_join_leave_and_reset_keep_each_agents_steering(ckpt) -> None:
    crowd = Crowd(ckpt, 2, rng=3)
    for _ in range(30):
        crowd.step(0.0, 0.0, movement=["run", "walk"], turn=[60.0, None])
    assert crowd.steering.on.tolist() == [True, False]
    theta = crowd.steering.theta[0]
    assert theta == pytest.approx(np.radians(60.0) * 29 / FPS)
    i = crowd.add(np.random.default_rng(5))
    crowd.step(0.0, 0.0, movement=["run", "walk", "dash"])
    assert crowd.steering.on.tolist() == [True, False, False] and crowd.switch.current[2] == 5
    crowd.remove(1)
    assert len(crowd.steering.on) == len(crowd.switch.current) == 2 and i == 2
    assert crowd.steering.theta[0] == theta  # agent 0 stays steered, at turn 0 now
    crowd.reset(0)
    poses = crowd.step(0.0, 0.0)
    assert crowd.steering.theta[0] == 0.0 and crowd.steering.on[0]  # started over, steered
    assert np.hypot(*poses.root_position[0, [0, 2]]) < 50.0  # back at its start


def test_bad_commands_are_one_line_errors(ckpt) -> None:
    crowd = Crowd(ckpt, 2, rng=0)
    for kw, message in (
        ({"movement": ["walk"]}, "2 agents need 2 movements"),
        ({"movement": ["walk", "fly"]}, "choose one of walk, walk-back"),
        ({"turn": [float("inf"), 0.0]}, "finite turn rates"),
        ({"turn": float("nan")}, "finite number"),
        ({"target": [(0.0, 1.0, 2.0), None]}, "finite .x, z. point"),
        ({"target": [(0.0, 1.0)]}, "2 agents need 2"),
    ):
        with pytest.raises(ConfigError, match=message):
            crowd.step(0.0, 0.0, **kw)
    walker = Crowd(load_checkpoint(model_path("bandai-walk")), 1, rng=0)
    with pytest.raises(ConfigError, match="no movement context"):
        walker.step(0.0, 0.0, movement="run")
    walker.step(0.0, 0.0, turn=10.0, target=(100.0, 100.0))  # steering needs no movement


def test_a_named_side_step_follows_a_path_sideways(ckpt) -> None:
    """A target with a named side step steers that step's travel (not the facing) along
    the path: the agent keeps to the figure-8 side-stepping (it used to face the target and
    step off the path: 2.5 m off on average)."""
    pts = figure_eight(400.0)
    agent = Agent(ckpt, rng=0)
    follower = PathFollower(pts, loop=True)
    xz = [np.zeros(2)]
    for _ in range(12 * FPS):
        pose = agent.step(0.0, 0.0, movement="walk-left", target=follower.target(xz[-1]))
        xz.append(np.asarray(pose.root_position, np.float64)[[0, 2]])
    d = path_distance(np.array(xz[1:]), pts)
    assert d.max() < 40.0 and follower.progress > 0.2 * len(follower.points), d.max()
    assert agent.crowd.switch.current[0] == movement_types(ckpt.context).index("walk-left")
