"""The motion-quality criteria on every shipped model, on short clips: in every recorded zone the
generated jerk (evaluate/smoothness.py) is at most 1.3x the recordings' and no 1-s window stalls
(joint speed under a tenth of the zone's recorded one). The paper's unsmoothed frames are shown
to fail the jerk criterion, so the check is one that can fail."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from affectmotion.affect import zone_centre, zone_of
from affectmotion.corpus.builtin import load_corpus
from affectmotion.evaluate import smoothness as S
from affectmotion.evaluate.body import Body, to_body
from affectmotion.generate import generate, generation_motions
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.pretrained import model_path

MODELS = {
    "bandai-walk": "bandai-walk",
    "bandai-walk-tempo": "bandai-walk",
    "bandai-walk-2000": "bandai-walk",
    "moda-positions": "moda-positions",
}
CLIPS, FRAMES = 3, 300
MAX_JERK_RATIO = 1.3


@cache
def _recorded(corpus: str, data_root: str) -> dict[str, list[Body]]:
    out: dict[str, list[Body]] = {}
    for c in load_corpus(corpus, data_root, labelled_only=True):
        out.setdefault(zone_of(c.labels["valence"], c.labels["arousal"]), []).append(
            to_body(c.motion)
        )
    return out


def _generated(name: str, zone: str, smoothing: str) -> list[Body]:
    ck = load_checkpoint(model_path(name))
    v, a = zone_centre(zone)
    values = ck.context.from_affect(np.full(FRAMES, v), np.full(FRAMES, a))
    gen = generate(ck, values, FRAMES, count=CLIPS, rng=5, smoothing=smoothing)
    return [to_body(m) for m in generation_motions(ck, gen)]


@pytest.mark.parametrize("name", list(MODELS))
def test_every_recorded_zone_is_smooth_and_alive(name: str, data_root) -> None:
    recorded = _recorded(MODELS[name], str(data_root))
    report = {}
    for zone, rec in sorted(recorded.items()):
        gen = _generated(name, zone, "zero-phase")
        jerk = S.ratio(S.mean_jerk(gen), S.mean_jerk(rec))
        stalled = S.stalled_share(gen, S.mean_joint_speed(rec))
        report[zone] = (round(jerk, 2), round(stalled, 2))
    too_jerky = {z: r for z, r in report.items() if not r[0] <= MAX_JERK_RATIO}
    stalled = {z: r for z, r in report.items() if r[1] > 0}
    assert not too_jerky, f"{name}: jerk ratio above {MAX_JERK_RATIO}: {too_jerky}"
    assert not stalled, f"{name}: stalled windows: {stalled}"


def test_the_papers_frames_fail_the_jerk_criterion(data_root) -> None:
    recorded = _recorded("bandai-walk", str(data_root))
    zone = "NVNA"
    raw = S.ratio(S.mean_jerk(_generated("bandai-walk", zone, "none")), S.mean_jerk(recorded[zone]))
    assert raw > 1.6  # the Gibbs chains' frame-to-frame noise: ~2.4x the recordings'
