"""The tempo context (beyond the paper): the affect table, the coding's implied dimensions, the
tempo labels of real clips, and a tempo model trained, generated and driven end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _generate_helpers import OUTSIDE, walk_clips, walk_paths, walks_manifest
from affectmotion.affect import AffectTable, ContextCoding
from affectmotion.cli.main import main
from affectmotion.corpus.tempo import TEMPO, TempoScale, add_tempo, clip_speed, tempo_table
from affectmotion.errors import ConfigError
from affectmotion.generate import Agent, constant, generate, transition
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.training import load_config, resume, train, train_without_zone

#: a tempo model's settings: valence, arousal and the walking speed, and the constant unit
TEMPO_MODEL = {
    ("data", "context"): ["valence", "arousal", TEMPO],
    ("model", "context_constant"): True,
}

GRID = np.array([[0.0, 1.0, 3.0], [1.0, 2.0, 4.0], [2.0, 3.5, 6.0]])  # rows valence -1, 0, 1


def test_the_table_is_exact_at_the_zones_bilinear_between_and_linear_beyond() -> None:
    t = AffectTable(tuple(map(tuple, GRID)))
    for i, v in enumerate((-1, 0, 1)):
        for j, a in enumerate((-1, 0, 1)):
            assert t(v, a) == pytest.approx(GRID[i, j])
    assert t(0.5, 0.5) == pytest.approx(GRID[1:, 1:].mean())
    assert t(-0.5, -1) == pytest.approx(0.5)
    # beyond +-1 the end segment goes on: arousal 1.5 at valence 0 is 4 + (4 - 2) / 2
    assert t(0.0, 1.5) == pytest.approx(5.0)
    assert t(-1.5, 0.0) == pytest.approx(0.5)
    # every row rises with arousal, so the table does at any valence, extrapolation included
    a = np.linspace(-2, 2, 41)
    for v in np.linspace(-1.8, 1.8, 13):
        assert np.all(np.diff(t(np.full_like(a, v), a)) > 0)
    # bounds (the training range) stop the extrapolation, not the table inside them
    b = AffectTable(tuple(map(tuple, GRID)), lo=-0.5, hi=6.5)
    assert b(-1.5, -1.5) == -0.5 and b(1.5, 1.5) == 6.5 and b(0.5, 0.5) == t(0.5, 0.5)
    assert AffectTable.from_dict(b.to_dict()) == b
    with pytest.raises(ConfigError, match="bounds"):
        AffectTable(tuple(map(tuple, GRID)), lo=0.5)


def test_a_zone_without_data_gets_the_additive_fit() -> None:
    rows, cols = np.array([-1.0, 0.5, 2.0]), np.array([0.0, 0.3, 1.7])
    additive = rows[:, None] + cols[None, :]
    means = {(i - 1, j - 1): additive[i, j] for i in range(3) for j in range(3)}
    del means[(1, -1)]  # HVLA, never recorded
    t = AffectTable.from_zone_means(means)
    assert np.allclose(np.asarray(t.values), additive)
    with pytest.raises(ConfigError, match="every valence row"):
        AffectTable.from_zone_means({(v, a): 0.0 for v in (-1, 0) for a in (-1, 0, 1)})


def test_the_coding_completes_implied_dimensions_and_round_trips() -> None:
    t = AffectTable(tuple(map(tuple, GRID)))
    c = ContextCoding(("valence", "arousal", TEMPO), constant=True, implied={TEMPO: t})
    assert c.commanded == ("valence", "arousal")
    va = np.array([[0.5, 0.5], [1.5, -1.0]])
    full = c.complete(va, c.commanded)
    assert full.shape == (2, 3)
    assert np.allclose(full[:, :2], va) and np.allclose(full[:, 2], t(va[:, 0], va[:, 1]))
    # given explicitly, the tempo is used as it is
    assert np.allclose(c.complete([[0.0, 0.0, -2.5]], c.names), [[0.0, 0.0, -2.5]])
    back = ContextCoding.from_dict(c.to_dict())
    assert back == c
    assert np.allclose(back.complete(va, back.commanded), full)
    with pytest.raises(ConfigError, match="arousal"):
        c.complete([[0.5]], ["valence"])
    with pytest.raises(ConfigError, match="need valence and arousal"):
        ContextCoding(("valence", TEMPO), implied={TEMPO: t})


def _hips_speed(path: Path) -> float:
    """Mean horizontal speed of the hips, computed here from the joint positions."""
    from affectmotion.mocap.bvh import read_bvh

    m = read_bvh(path)
    xz = m.positions()[:, m.skeleton.names.index("Hips")][:, [0, 2]]
    return float(np.linalg.norm(np.diff(xz, axis=0), axis=1).mean() * m.fps)


def test_tempo_labels_are_z_scores_of_the_real_clips_speeds(data_root: Path) -> None:
    clips = walk_clips(data_root)
    scale = add_tempo(clips)
    speeds = np.array([_hips_speed(p) for p in walk_paths(data_root)])
    labels = np.array([c.labels[TEMPO] for c in clips])
    assert np.allclose(labels, (speeds - speeds.mean()) / speeds.std(), atol=0.05)
    assert scale.mean == pytest.approx(speeds.mean(), rel=0.02)
    assert np.allclose(scale.speed(labels), [clip_speed(c) for c in clips])
    # on a given scale (the checkpoint's) the labels are the same
    again = walk_clips(data_root)
    add_tempo(again, TempoScale(scale.mean, scale.std))
    assert np.allclose([c.labels[TEMPO] for c in again], labels)
    # a corpus with a tempo column of its own is refused, not overwritten
    with pytest.raises(ConfigError, match="already has a 'tempo' label"):
        add_tempo(again)
    # the table holds each zone's mean tempo; sad (LVLA) walks slower than happy (HVHA)
    t = tempo_table(clips)
    sad = np.mean([c.labels[TEMPO] for c in clips if c.labels["style"] == "sad"])
    assert t(-1, -1) == pytest.approx(sad) and t(-1, -1) < t(1, 1)
    # an exaggerated state asks for no tempo beyond the slowest and the fastest clip
    assert t(-3, -3) == pytest.approx(labels.min()) and t(3, 3) <= labels.max()


def test_a_clip_too_short_for_a_speed_is_named(data_root: Path) -> None:
    clip = walk_clips(data_root)[0]
    clip.motion = clip.motion.slice(0, 1)
    with pytest.raises(ConfigError, match=clip.name):
        clip_speed(clip)


@pytest.fixture(scope="module")
def tempo_model(data_root: Path, tmp_path_factory) -> Path:
    """A tiny tempo model (the paper's settings otherwise) with the context valence, arousal,
    tempo and the constant unit."""
    tmp = tmp_path_factory.mktemp("tempo")
    out = tmp / "tempo.npz"
    sizes = {("model", "n_hidden"): 24, ("model", "n_factors"): 16, ("train", "epochs"): 4}
    more = {("data", "holdout"): ["none"], ("train", "eval_every"): 0}
    config = load_config("paper").with_overrides(sizes | more | TEMPO_MODEL)
    train(str(walks_manifest(data_root, tmp)), config, out=out, allow_outside=True)
    return out


def test_a_tempo_model_keeps_its_table_and_scale(tempo_model: Path, data_root: Path) -> None:
    ck = load_checkpoint(tempo_model)
    assert ck.context.names == ("valence", "arousal", TEMPO)
    assert ck.context.commanded == ("valence", "arousal") and ck.model.config.n_context == 4
    clips = walk_clips(data_root)
    scale = add_tempo(clips)
    assert ck.meta.tempo_scale == pytest.approx(scale.to_dict())
    expected = tempo_table(clips)
    assert np.allclose(np.asarray(ck.context.implied[TEMPO].values), np.asarray(expected.values))


def test_generation_takes_the_tempo_from_the_affect_unless_given(tempo_model: Path) -> None:
    ck = load_checkpoint(tempo_model)
    t = ck.context.implied[TEMPO]
    gen = generate(ck, transition((-1, -1), (1, 1), 10, 20), 40, rng=3, smoothing="causal")
    v, a = gen.context[0, :, 0], gen.context[0, :, 1]
    assert np.allclose(gen.context[0, :, 2], t(v, a), atol=1e-5)
    assert gen.context[0, -1, 2] > gen.context[0, 0, 2]
    fast = generate(ck, constant(-1, -1, 2.0, names=ck.context.names), 40, rng=3)
    assert np.all(fast.context[..., 2] == 2.0)
    assert not np.allclose(fast.rows, generate(ck, constant(-1, -1), 40, rng=3).rows)
    # an agent given only valence and arousal makes the same frames as the batch
    agent = Agent(ck, rng=3, record=True)
    sched = gen.context[0]
    for f in range(40):
        pose = agent.step(sched[f, 0], sched[f, 1])
    assert np.allclose(pose.context[2], sched[-1, 2])
    assert np.allclose(agent.rows(), gen.rows[0], atol=1e-5)


def test_the_cli_generates_with_and_without_a_tempo(tempo_model: Path, tmp_path: Path) -> None:
    def run(*args: str) -> int:
        return main(["generate", "--model", str(tempo_model), *map(str, args), "--quiet"])

    implied = tmp_path / "implied.npy"
    given = tmp_path / "given.npy"
    assert run("--valence", -1, "--arousal", -1, "--frames", 30, "--out", implied, "--seed", 1) == 0
    assert run("--valence", -1, "--arousal", -1, "--frames", 30, "--out", given, "--seed", 1,
               "--context", "tempo=2") == 0  # fmt: skip
    ck = load_checkpoint(tempo_model)
    same = generate(ck, constant(-1, -1), 30, rng=1).rows[0]
    assert np.allclose(np.load(implied), same, atol=1e-5)
    assert not np.allclose(np.load(given), same)
    csv = tmp_path / "keys.csv"
    csv.write_text("frame,valence,arousal\n0,-1,-1\n20,1,1\n")
    assert run("--schedule", csv, "--frames", 30, "--out", tmp_path / "ramp.npy") == 0


def test_the_viewer_drives_a_tempo_model_from_the_pad(tempo_model: Path) -> None:
    import asyncio

    from affectmotion.apps.web.session import Hub

    ck = load_checkpoint(tempo_model)
    hub = Hub(ck, fps=30.0, seed=1)
    slow, fast = hub.join(), hub.join()

    async def ticks() -> None:
        for _ in range(3):
            await hub.tick()

    asyncio.run(ticks())
    slow.current[:], fast.current[:] = (-1.0, -1.0), (1.0, 1.0)
    values = hub._values()
    t = ck.context.implied[TEMPO]
    assert np.allclose(values[:, 2], [t(-1, -1), t(1, 1)])
    assert slow.frames_sent == fast.frames_sent == 3


def test_a_viewer_client_sets_the_tempo_and_gives_it_back(tempo_model: Path) -> None:
    import asyncio

    from affectmotion.apps.web.server import handle_text
    from affectmotion.apps.web.session import Hub

    ck = load_checkpoint(tempo_model)
    t = ck.context.implied[TEMPO]
    hub = Hub(ck, fps=30.0, seed=1, affect_rate=1.5)
    mover, still = hub.join(), hub.join()
    hello = hub.hello(mover)["tempo"]
    assert (hello["lo"], hello["hi"]) == (t.lo, t.hi) and hello["value"] is None
    assert hello["mean"] == ck.meta.tempo_scale["mean"]
    step = 1.5 / 30.0
    seen: list[float] = []

    async def ticks(n: int) -> None:
        for _ in range(n):
            await hub.tick()
            seen.append(float(hub._values()[0, 2]))

    asyncio.run(ticks(2))
    assert seen[-1] == pytest.approx(t(0, 0))
    ack = handle_text(mover, hub, '{"type": "tempo", "tempo": 2}')
    assert ack == {"type": "ack", "tempo": 2.0, "clamped": False}
    n = int(np.ceil((2.0 - t(0, 0)) / step)) + 2
    asyncio.run(ticks(n))
    # from the affect's tempo to the one asked, by at most one step a tick, never past it
    moves = np.diff(seen[1:])
    assert np.all(moves >= -1e-6) and np.all(moves <= step + 1e-5)
    assert seen[-1] == pytest.approx(2.0) and mover.tempo == 2.0
    assert hub._values()[1, 2] == pytest.approx(t(0, 0))  # the other client's is its own
    # given back: down to the affect's tempo, then the affect's again
    handle_text(mover, hub, '{"type": "tempo", "tempo": null}')
    asyncio.run(ticks(n))
    assert mover.tempo is None and seen[-1] == pytest.approx(t(0, 0))
    assert np.all(np.abs(np.diff(seen[-n:])) <= step + 1e-5)
    assert still.tempo is None and still.frames_sent == mover.frames_sent


@pytest.mark.parametrize("valence", [-1.0, 0.0, 1.0])
def test_the_shipped_tempo_model_walks_faster_with_arousal_and_with_tempo(valence: float) -> None:
    """The shipped tempo model (trained with time-scaled copies): at every valence the walking
    speed rises with commanded arousal, and at a given affect with a given tempo."""
    from affectmotion.generate import quality as Q
    from affectmotion.generate.export import generation_motions
    from affectmotion.pretrained import model_path

    ck = load_checkpoint(model_path("bandai-walk-tempo"))

    def speed(*state: float) -> float:
        with np.errstate(all="ignore"):
            gen = generate(ck, constant(*state, names=ck.context.names[: len(state)]), 390,
                           count=2, rng=0)  # fmt: skip
        return float(np.mean([Q.walking_speed(m.slice(90, 390)).mean()
                              for m in generation_motions(ck, gen)]))  # fmt: skip

    by_arousal = [speed(valence, a) for a in (-1.0, 0.0, 1.0)]
    assert np.all(np.diff(by_arousal) > 0), by_arousal
    by_tempo = [speed(valence, 0.0, t) for t in (-2.0, 0.0, 2.0)]
    assert np.all(np.diff(by_tempo) > 0), by_tempo


def test_a_tempo_run_resumes_to_the_weights_of_one_longer_run(data_root: Path, tmp_path) -> None:
    manifest = str(walks_manifest(data_root, tmp_path))
    sizes = {("model", "n_hidden"): 12, ("model", "n_factors"): 6}
    context = {("data", "context"): ["valence", "arousal", TEMPO]}
    config = load_config("small").with_overrides(sizes | context)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    train(manifest, config.with_overrides({("train", "epochs"): 2}), seed=2, out=a, **OUTSIDE)
    resume(a, overrides={("train", "epochs"): 3}, **OUTSIDE)
    train(manifest, config.with_overrides({("train", "epochs"): 3}), seed=2, out=b, **OUTSIDE)
    ca, cb = load_checkpoint(a), load_checkpoint(b)
    for k, w in cb.model.to_arrays().items():
        np.testing.assert_array_equal(ca.model.params[k], w, err_msg=k)
    assert ca.context == cb.context and ca.meta.tempo_scale == cb.meta.tempo_scale


def test_a_zone_held_out_of_a_tempo_model_leaves_no_tempo_behind(
    tempo_model: Path, data_root: Path
) -> None:
    from affectmotion.corpus.tempo import label_like

    ck = load_checkpoint(tempo_model)
    clips = walk_clips(data_root)
    label_like(ck.context, ck.meta.tempo_scale, clips)
    new = train_without_zone(ck, clips, "LVLA", np.random.default_rng(0), epochs=1)
    kept = [c for c in walk_clips(data_root) if c.labels["style"] != "sad"]
    scale = add_tempo(kept)
    assert new.meta.tempo_scale == pytest.approx(scale.to_dict())
    assert new.meta.tempo_scale != pytest.approx(ck.meta.tempo_scale)
    # LVLA's tempo is the additive fit of the other zones, not the sad takes' mean
    means = {}
    for c in kept:
        means.setdefault((round(c.valence), round(c.arousal)), []).append(c.labels[TEMPO])
    fit = AffectTable.from_zone_means({k: float(np.mean(v)) for k, v in means.items()})
    assert new.context.implied[TEMPO](-1, -1) == pytest.approx(
        max(fit(-1, -1), min(c.labels[TEMPO] for c in kept))
    )
    assert "LVLA" not in new.meta.zone_frames
    assert np.all(np.isfinite(generate(new, constant(-1, -1), 10, rng=0).rows))
