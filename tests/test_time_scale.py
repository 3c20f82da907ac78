"""Time-scaled training copies (beyond the paper): real walks played faster and slower, and a
tempo model trained on them (``[data] time_scales``, ``affectmotion train --time-scale``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _generate_helpers import OUTSIDE, walk_clips, walks_manifest
from affectmotion.corpus import time_scaled
from affectmotion.corpus.tempo import TEMPO, add_tempo, clip_speed, tempo_table
from affectmotion.errors import ConfigError
from affectmotion.generate import constant, generate
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.training import load_config, resume, train, train_without_zone
from test_tempo import TEMPO_MODEL


def test_a_copy_walks_the_same_path_at_rate_times_the_pace(data_root: Path) -> None:
    clips = walk_clips(data_root)[:4]
    fast, slow = time_scaled(clips, [1.25]), time_scaled(clips, [0.8])
    for take, f, s in zip(clips, fast, slow, strict=True):
        assert f.name == f"{take.name}@x1.25" and s.name == f"{take.name}@x0.8"
        assert f.group == s.group == take.group and f.labels["time_scale"] == 1.25
        assert f.labels["valence"] == take.labels["valence"] and f.motion.fps == take.motion.fps
        n = take.n_frames
        assert f.n_frames == int((n - 1) / 1.25) + 1 and s.n_frames == int((n - 1) / 0.8) + 1
        assert clip_speed(f) == pytest.approx(1.25 * clip_speed(take), rel=0.01)
        assert clip_speed(s) == pytest.approx(0.8 * clip_speed(take), rel=0.01)
        # every fourth frame of the fast copy is a recorded pose (4 x 1.25 = 5 source frames)
        p, q = take.motion.positions(), f.motion.positions()
        np.testing.assert_allclose(q[::4], p[: 5 * len(q[::4]) : 5], atol=1e-6)
        # in between, every joint lies between the two recorded poses around it (no flips
        # from averaging Euler angles): no farther from the one before than the one after is
        r = s.motion.positions()
        i0 = np.minimum(np.floor(np.arange(len(r)) * 0.8).astype(int), n - 2)
        gap = np.linalg.norm(p[i0 + 1] - p[i0], axis=-1)
        assert np.all(np.linalg.norm(r - p[i0], axis=-1) <= gap + 0.5)
    assert len(time_scaled(clips, [0.8, 1.2])) == 2 * len(clips)


@pytest.mark.parametrize("rate", [1.0, 0.0, -0.5, 5.0, float("nan")])
def test_a_rate_outside_the_range_is_refused(data_root: Path, rate: float) -> None:
    with pytest.raises(ConfigError, match="time scale"):
        time_scaled(walk_clips(data_root)[:1], [0.8, rate])


@pytest.fixture(scope="module")
def scaled_model(data_root: Path, tmp_path_factory) -> Path:
    """A tiny tempo model trained with ``--time-scale 0.8 1.2`` and the 002 takes held out."""
    tmp = tmp_path_factory.mktemp("scaled")
    out = tmp / "scaled.npz"
    sizes = {("model", "n_hidden"): 16, ("model", "n_factors"): 8, ("train", "epochs"): 2}
    more = {("data", "holdout"): ["*_002"], ("train", "eval_every"): 0}
    more |= {("data", "time_scales"): [0.8, 1.2]}
    config = load_config("paper").with_overrides(sizes | more | TEMPO_MODEL)
    train(str(walks_manifest(data_root, tmp)), config, out=out, allow_outside=True)
    return out


def test_the_copies_train_on_the_takes_scale_and_stay_with_their_takes(
    scaled_model: Path, data_root: Path
) -> None:
    ck = load_checkpoint(scaled_model)
    assert ck.config["data"]["time_scales"] == [0.8, 1.2]
    names = set(ck.meta.train_clips)
    held = set(ck.meta.heldout_clips)
    takes = [c for c in walk_clips(data_root) if c.name not in {n.split("@")[0] for n in held}]
    assert names == {f"{c.name}{s}" for c in takes for s in ("", "@x0.8", "@x1.2")}
    assert held and all(n.split("@")[0].endswith("_002") for n in held) and len(held) % 3 == 0
    # the tempo scale is the recorded takes' (all of them, held-out ones too, as without copies)
    recorded = walk_clips(data_root)
    scale = add_tempo(recorded)
    assert ck.meta.tempo_scale == pytest.approx(scale.to_dict())
    # the table is the recorded takes': the copies widen neither its zones nor its bounds, so
    # an exaggerated state asks for no pace beyond a recorded one
    recorded = [c for c in recorded if c.name in names]
    assert ck.context.implied[TEMPO] == tempo_table(recorded)
    copies = [c for c in time_scaled(recorded, [0.8]) if c.zone == "LVLA"]
    assert tempo_table(recorded + copies) == tempo_table(recorded)
    assert np.all(np.isfinite(generate(ck, constant(-1.5, -1.5), 20, rng=0).rows))


def test_a_time_scaled_run_resumes_on_the_same_copies(data_root: Path, tmp_path: Path) -> None:
    manifest = str(walks_manifest(data_root, tmp_path))
    sizes = {("model", "n_hidden"): 8, ("model", "n_factors"): 4}
    config = load_config("small").with_overrides(sizes | {("data", "time_scales"): [1.3]})
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    train(manifest, config.with_overrides({("train", "epochs"): 1}), seed=1, out=a, **OUTSIDE)
    resume(a, overrides={("train", "epochs"): 2}, **OUTSIDE)
    train(manifest, config.with_overrides({("train", "epochs"): 2}), seed=1, out=b, **OUTSIDE)
    ca, cb = load_checkpoint(a), load_checkpoint(b)
    assert any(n.endswith("@x1.3") for n in ca.meta.train_clips)
    for k, w in cb.model.to_arrays().items():
        np.testing.assert_array_equal(ca.model.params[k], w, err_msg=k)


def test_a_zone_held_out_is_retrained_with_the_copies(scaled_model: Path, data_root: Path) -> None:
    from affectmotion.corpus.tempo import label_like

    ck = load_checkpoint(scaled_model)
    clips = walk_clips(data_root)
    label_like(ck.context, ck.meta.tempo_scale, clips)
    new = train_without_zone(ck, clips, "HVHA", np.random.default_rng(0), epochs=1)
    kept = {c.name for c in clips if c.labels["style"] != "happy"}
    assert set(new.meta.train_clips) == {f"{n}{s}" for n in kept for s in ("", "@x0.8", "@x1.2")}
    kept_clips = [c for c in walk_clips(data_root) if c.name in kept]
    assert new.meta.tempo_scale == pytest.approx(add_tempo(kept_clips).to_dict())
    # its seed windows are vetted like a trained model's, against the recorded takes it kept
    vetting = new.meta.seed_vetting
    assert vetting["seconds"] > 0 and not vetting["skipped"] and "HVHA" not in new.seeds
