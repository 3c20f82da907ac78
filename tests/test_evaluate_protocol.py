"""Scoring sets against the recordings, the recorded ideal, and the report files."""

from __future__ import annotations

import base64
import json
import math

import numpy as np
import pytest

from affectmotion.corpus import load_corpus
from affectmotion.corpus.labels import read_labels
from affectmotion.errors import ConfigError
from affectmotion.evaluate.assembly import assemble_report, set_plot_data
from affectmotion.evaluate.body import Body
from affectmotion.evaluate.report import json_safe, write_report
from affectmotion.evaluate.scoring import build_reference, score_clips, score_recorded
from affectmotion.evaluate.table import featurise


@pytest.fixture(scope="module")
def corpus(data_root):
    return load_corpus("bandai-walk", data_root, labelled_only=True)


@pytest.fixture(scope="module")
def ref(corpus):
    return build_reference(corpus, np.random.default_rng(0), "bandai-walk")


class _Clip:
    def __init__(self, motion, labels, name, group):
        self.motion, self.labels, self.name, self.group = motion, labels, name, group


def test_recordings_scored_as_a_candidate_look_recorded(ref, corpus):
    # dataset-2 takes of the three neutral-valence zones, commanded with their own labels
    cand = [c for c in corpus if c.labels.get("dataset") == "bandai-2"][::4]
    table = featurise(cand)
    s = score_clips(ref, table, np.random.default_rng(1), "recorded again")
    assert s["n_clips"] == len(cand) and s["valid_fraction"] == 1.0
    assert s["affect"]["arousal"]["accuracy"] > 0.8  # (these clips are in the training set)
    assert s["foot_skating"]["ratio"] < 0.1
    for zone in ("NVHA", "NVNA", "NVLA"):
        z = s["per_zone"][zone]
        assert z["recorded_clips"] > 0 and z["n_clips"] > 0
        # recognised ratings do not differ from the recordings' held-out ratings
        assert z["mann_whitney"]["arousal"]["p"] > 0.01
        assert z["hellinger_jerk"] < 0.2
    # the same clips slid sideways at 1 m/s: the feet skate and the motion is flagged
    slid = []
    for c in cand:
        pos = c.motion.positions(include_end_sites=True)
        t = np.arange(len(pos))[:, None, None] / c.motion.fps
        from affectmotion.mocap.positions import PointMotion

        sk = c.motion.skeleton
        moved = pos + t * np.array([100.0, 0.0, 0.0])  # cm
        motion = PointMotion(sk.point_names(True), sk.point_parents(True), moved, 30.0, c.name)
        slid.append(_Clip(motion, c.labels, c.name, c.group))
    s2 = score_clips(ref, featurise(slid), np.random.default_rng(1), "sliding")
    assert s2["foot_skating"]["ratio"] > 0.5
    assert s2["overall"]["fid"] > s["overall"]["fid"]


def test_diverged_and_short_clips_are_reported_not_fatal(ref, corpus):
    good = corpus[0]
    from affectmotion.mocap.positions import PointMotion

    sk = good.motion.skeleton
    pos = good.motion.positions(include_end_sites=True).copy()
    pos[10:] = np.nan
    bad = _Clip(PointMotion(sk.point_names(True), sk.point_parents(True), pos, 30.0, "bad"),
                {"valence": 1.0, "arousal": 1.0}, "bad", "x")  # fmt: skip
    short = _Clip(good.motion.slice(0, 10), {"valence": 1.0, "arousal": 1.0}, "short", "y")
    table = featurise([good, bad, short])
    assert table.invalid == ["bad"] and table.invalid_zones == ["HVHA"]
    s = score_clips(ref, table, np.random.default_rng(0), "mixed")
    assert s["diverged"] == ["bad"] and s["too_short"] == ["short"]
    assert s["valid_fraction"] == pytest.approx(1 / 3)
    assert s["per_zone"]["HVHA"]["diverged"] == 1
    with pytest.raises(ConfigError, match="no clip can be scored"):
        score_clips(ref, featurise([bad, short]), np.random.default_rng(0), "none")


def test_recorded_ideal_and_report_files(ref, tmp_path, browser):
    rng = np.random.default_rng(2)
    rec = score_recorded(ref, rng)
    assert rec["affect"]["arousal"]["balanced_accuracy"] > 0.7
    # the big zones split by take: features of one half are close to the other half
    assert rec["per_zone"]["NVNA"]["fid"] < 5 and rec["per_zone"]["NVNA"]["npss"] < 0.1
    report = assemble_report(ref, [rec], {"title": "test", "seed": 2})
    v = report["recogniser"]["held_out"]["valence"]
    weak = v["balanced_accuracy"] < 0.7 or v["spearman"] < 0.6
    weak |= any(row[i] < 0.5 * sum(row) for i, row in enumerate(v["confusion"]) if sum(row))
    assert any("Valence is weakly" in w for w in report["warnings"]) == weak
    print("\n" + "\n".join(report["warnings"]))
    jpath, hpath = write_report(tmp_path, report, set_plot_data(ref, {}))
    data = json.loads(jpath.read_text())  # strict JSON: NaN would not parse with allow_nan off
    assert data["sets"][0]["name"] == "recorded (held-out)"
    text = hpath.read_text()
    assert "http://" not in text and "https://" not in text  # self-contained
    imgs = text.count("data:image/png;base64,")
    assert imgs >= 4
    first = text.split("data:image/png;base64,")[1].split("'")[0]
    assert base64.b64decode(first)[:8] == b"\x89PNG\r\n\x1a\n"

    page = browser.new_page()  # the conftest's headless Chromium
    page.goto(hpath.as_uri())
    assert page.evaluate("document.images.length") == imgs
    assert page.evaluate("[...document.images].every(i => i.complete && i.naturalWidth > 0)")
    assert "Affect recogniser" in page.inner_text("body")
    page.close()


def test_json_safe():
    out = json_safe({"a": float("nan"), "b": np.float32(1.5), "c": np.arange(3), "d": [math.inf]})
    assert out == {"a": None, "b": 1.5, "c": [0, 1, 2], "d": [None]}


def test_read_labels(tmp_path):
    p = tmp_path / "labels.csv"
    p.write_text("file,valence,arousal,zone\na.bvh,0.5,-1,\nb.bvh,,,HVLA\n")
    assert read_labels(p) == {"a.bvh": (0.5, -1.0), "b.bvh": (1.0, -1.0)}
    p.write_text("name,zone\nx,QQQQ\n")
    with pytest.raises(ConfigError, match=r"labels.csv:2"):
        read_labels(p)
    p.write_text("valence,arousal\n1,1\n")
    with pytest.raises(ConfigError, match="file"):
        read_labels(p)


def test_body_guard():
    with pytest.raises(ValueError):
        Body(np.zeros((3, 4)), 30.0, None)  # type: ignore[arg-type]
