"""Movement types and steering (beyond the paper): the bandai-locomotion corpus, the movement
context of the shipped bandai-locomotion model, schedules and the Agent with a movement, the
turn-rate control and the path follower, and the errors for unknown movement names."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from affectmotion.affect import ContextCoding
from affectmotion.cli.main import main
from affectmotion.corpus import load_corpus
from affectmotion.corpus.movement import LOCOMOTION, MOVEMENT, movement_types, unit_name
from affectmotion.errors import ConfigError
from affectmotion.evaluate.movement import DIRECTION, facing_offset, root_motion
from affectmotion.generate import Agent, generate
from affectmotion.generate.export import generation_motions
from affectmotion.generate.schedule import context_array, read_schedule
from affectmotion.generate.steering import PathFollower, figure_eight, path_distance
from affectmotion.mocap.bvh import read_bvh
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import model_path
from affectmotion.training.clips import coding_of, with_movement, with_training_copies
from affectmotion.training.config import DataConfig, RunConfig

FPS = 30


@pytest.fixture(scope="module")
def corpus(data_root: Path):
    return load_corpus("bandai-locomotion", data_root)


@pytest.fixture(scope="module")
def ckpt():
    return load_checkpoint(model_path("bandai-locomotion"))


@pytest.fixture(scope="module")
def offset(corpus) -> float:
    return facing_offset([c.motion for c in corpus if c.labels[MOVEMENT] == "walk"])


def _gen(ckpt, movement: str, seed: int, seconds: float = 5.0, v: float = 1.0, a: float = 0.0):
    names = ("valence", "arousal", *(unit_name(m) for m in movement_types(ckpt.context)))
    from affectmotion.generate.schedule import Schedule

    row = [v, a, *(float(m == movement) for m in movement_types(ckpt.context))]
    gen = generate(ckpt, Schedule(np.array([0]), np.array([row]), names), int(seconds * FPS),
                   rng=seed)  # fmt: skip
    return generation_motions(ckpt, gen)[0]


def test_the_corpus_has_every_locomotion_type_of_the_annotated_styles(corpus) -> None:
    counts = Counter(c.labels[MOVEMENT] for c in corpus)
    assert set(counts) == set(LOCOMOTION)
    assert counts["walk"] == 16 and all(counts[m] == 8 for m in LOCOMOTION if m != "walk")
    assert all(c.labelled for c in corpus)
    assert {c.zone for c in corpus} == {"HVHA", "HVNA", "NVHA", "NVNA", "NVLA", "LVHA", "LVNA",
                                        "LVLA"}  # fmt: skip


def test_the_movement_context_is_one_implied_unit_per_type(corpus) -> None:
    config = RunConfig(data=DataConfig(context=("valence", "arousal", MOVEMENT)))
    clips, _ = with_training_copies(list(corpus), config.data)
    coding = with_movement(coding_of(config), clips)
    assert coding.names == ("valence", "arousal", *(unit_name(m) for m in LOCOMOTION))
    assert coding.commanded == ("valence", "arousal")
    run = next(c for c in clips if c.labels[MOVEMENT] == "run")
    assert coding.values_from_labels(run.labels).tolist() == [run.valence, run.arousal, 0, 0,
                                                              0, 0, 1, 0]  # fmt: skip
    # valence and arousal alone mean walking
    assert coding.from_affect(0.0, 0.0).tolist() == [0, 0, 1, 0, 0, 0, 0, 0]
    assert ContextCoding.from_dict(coding.to_dict()) == coding


def test_a_manifest_movement_column_gives_the_units(data_root: Path, tmp_path: Path) -> None:
    import shutil

    d = data_root / "bandai" / "dataset-1" / "data"
    rows = ["path,valence,arousal,movement"]
    for name, move in (("walk_happy_001", "walk"), ("run_sad_001", "jog")):
        shutil.copy(d / f"dataset-1_{name}.bvh", tmp_path / f"{name}.bvh")
        rows.append(f"{name}.bvh,0.5,0.5,{move}")
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    clips = load_corpus(str(tmp_path / "m.csv"))
    assert [c.labels[MOVEMENT] for c in clips] == ["walk", "jog"]
    config = RunConfig(data=DataConfig(context=("valence", "arousal", MOVEMENT)))
    clips, _ = with_training_copies(clips, config.data)
    coding = with_movement(coding_of(config), clips)
    assert movement_types(coding) == ("walk", "jog")  # the Bandai names first, then the others
    (tmp_path / "m.csv").write_text("path,valence,arousal\nwalk_happy_001.bvh,0.5,0.5\n")
    with pytest.raises(ConfigError, match="no 'movement' label"):
        with_training_copies(load_corpus(str(tmp_path / "m.csv")), config.data)


def test_the_recordings_move_in_their_direction(corpus, offset) -> None:
    hits = [root_motion(c.motion, offset).direction == DIRECTION[c.labels[MOVEMENT]]
            for c in corpus]  # fmt: skip
    assert sum(hits) >= len(hits) - 2


def test_the_shipped_model_moves_the_commanded_way(ckpt, offset) -> None:
    assert movement_types(ckpt.context) == LOCOMOTION
    got = {m: root_motion(_gen(ckpt, m, seed=1), offset) for m in LOCOMOTION}
    for m in ("walk", "walk-back", "walk-left", "walk-right", "run"):
        assert got[m].direction == DIRECTION[m], (m, got[m])
    assert got["run"].speed > 1.3 * got["walk"].speed


def test_a_schedule_movement_column_sets_the_units_per_keyframe(
    ckpt, tmp_path: Path, offset
) -> None:
    f = tmp_path / "s.csv"
    f.write_text("frame,valence,arousal,movement\n0,1,0,walk\n119,1,0,walk\n120,1,0,run\n"
                 "239,1,0,run\n240,1,0,walk\n359,1,0,walk\n")  # fmt: skip
    sched = read_schedule(f)
    assert sched.names == ("valence", "arousal", "movement:run", "movement:walk")
    values = context_array(ckpt, sched, 360, 1)[0]
    col = {m: ckpt.context.names.index(unit_name(m)) for m in LOCOMOTION}
    assert values[10, col["walk"]] == 1 and values[10, col["run"]] == 0
    assert values[200, col["run"]] == 1 and values[200, col["walk"]] == 0
    assert np.all(values[:, col["dash"]] == 0)  # not the default walk's 1 either
    # the switches blend the model's history into the new type (generate/switching.py)
    out = tmp_path / "wrw.bvh"
    assert main(["generate", "--model", "bandai-locomotion", "--schedule", str(f), "--seed", "0",
                 "--out", str(out), "--no-foot-ik", "--quiet"]) == 0  # fmt: skip
    m = read_bvh(out)
    speed = [root_motion(m.slice(k * 120 + 40, (k + 1) * 120), offset).speed for k in range(3)]
    assert speed[1] > 1.5 * speed[0] and speed[1] > 1.5 * speed[2] and speed[1] > 150


def test_the_agent_takes_a_movement(ckpt, offset) -> None:
    agent = Agent(ckpt, rng=0, record=True)
    for _ in range(120):
        pose = agent.step(1.0, 0.0, movement="walk-back")
    assert pose.context[ckpt.context.names.index("movement:walk-back")] == 1
    assert pose.context[ckpt.context.names.index("movement:walk")] == 0
    assert root_motion(agent.motion(), offset).direction == "back"
    for _ in range(120):  # a switch: the history is blended into a run window
        agent.step(1.0, 0.0, movement="run")
    run = root_motion(agent.motion().slice(150, 240), offset)
    assert run.direction == "forward" and run.speed > 150


def test_unknown_movement_names_are_one_line_errors(ckpt, tmp_path: Path, capsys) -> None:
    with pytest.raises(ConfigError, match="choose one of walk, walk-back"):
        Agent(ckpt, rng=0).step(0.0, 0.0, movement="fly")
    f = tmp_path / "s.csv"
    f.write_text("frame,valence,arousal,movement\n0,0,0,walk\n30,0,0,crawl\n")
    with pytest.raises(ConfigError, match=r"crawl.*choose one of"):
        context_array(ckpt, read_schedule(f), 40, 1)
    out = tmp_path / "x.bvh"
    base = ["generate", "--valence", "0", "--arousal", "0", "--frames", "5", "--out", str(out)]
    for model, movement, message in (
        ("bandai-locomotion", "fly", "choose one of walk, walk-back, walk-left"),
        ("bandai-walk", "run", "no movement context"),
    ):
        assert main([*base, "--model", model, "--movement", movement, "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_generate_movement_and_turn_write_the_commanded_motion(
    ckpt, tmp_path: Path, offset
) -> None:
    args = ["generate", "--model", "bandai-locomotion", "--valence", "1", "--arousal", "0",
            "--frames", "150", "--seed", "0", "--no-foot-ik", "--quiet", "--out"]  # fmt: skip
    assert main([*args, str(tmp_path / "run.bvh"), "--movement", "run"]) == 0
    assert main([*args, str(tmp_path / "walk.bvh")]) == 0
    assert main([*args, str(tmp_path / "turn.bvh"), "--turn", "30"]) == 0
    run, walk, turned = (root_motion(read_bvh(tmp_path / f"{n}.bvh"), offset)
                         for n in ("run", "walk", "turn"))  # fmt: skip
    assert run.speed > 1.3 * walk.speed
    # the same frames turned 30 degrees/s more: 149 frame steps of 1 degree
    assert turned.heading_change - walk.heading_change == pytest.approx(149.0, abs=2.0)
    assert turned.speed == pytest.approx(walk.speed, rel=0.02)


def test_the_path_follower_keeps_to_a_figure_eight(ckpt) -> None:
    pts = figure_eight(400.0)
    agent = Agent(ckpt, rng=0)
    follower = PathFollower(pts, loop=True)
    xz = [np.zeros(2)]
    for _ in range(20 * FPS):
        pose = agent.step(0.0, 0.0, target=follower.target(xz[-1]))
        xz.append(np.asarray(pose.root_position, np.float64)[[0, 2]])
    d = path_distance(np.array(xz[1:]), pts)
    assert d.max() < 30.0 and follower.progress > 0.3 * len(follower.points)


def test_generate_path_follows_a_csv_path(tmp_path: Path) -> None:
    path = tmp_path / "path.csv"
    path.write_text("x,z\n0,0\n0,300\n300,600\n")
    out = tmp_path / "p.bvh"
    assert main(["generate", "--model", "bandai-locomotion", "--valence", "0", "--arousal",
                 "0", "--frames", "600", "--path", str(path), "--seed", "0", "--out", str(out),
                 "--no-foot-ik", "--quiet"]) == 0  # fmt: skip
    m = read_bvh(out)
    from affectmotion.mocap.kinematics import body_points

    pos, _, root = body_points(m)
    xz = pos[:, root][:, [0, 2]]
    assert path_distance(xz, np.array([[0, 0], [0, 300], [300, 600]]), loop=False).max() < 40
    assert np.hypot(*(xz[-1] - [300, 600])) < 80  # it got to the end
