"""Study statistics against scipy's reference functions and a hand-computed Cronbach's alpha;
the analysis report (JSON, figure, self-contained HTML)."""

from __future__ import annotations

import base64
import io
import json
import math
import re

import numpy as np
import pytest
from PIL import Image
from scipy import stats

from affectmotion.apps.study.manifest import StudyClip, StudyManifest
from affectmotion.apps.study.report import html_report, write_analysis
from affectmotion.apps.study.stats import analyze, cronbach_alpha, mann_whitney, mean_ci
from affectmotion.apps.study.storage import RatingRecord


def test_cronbach_alpha_matches_a_hand_computed_example() -> None:
    # 4 clips (cases, rows) rated by 3 raters (items, columns).
    scores = np.array([[2, 3, 1], [4, 5, 4], [3, 3, 2], [5, 4, 5]], dtype=float)
    # Item (rater) sample variances, by hand:
    #   rater 1: 2,4,3,5  mean 3.5   squared deviations 2.25+0.25+0.25+2.25 = 5     -> 5/3
    #   rater 2: 3,5,3,4  mean 3.75  0.5625+1.5625+0.5625+0.0625          = 2.75  -> 2.75/3
    #   rater 3: 1,4,2,5  mean 3     4+1+1+4                               = 10    -> 10/3
    # Totals per clip: 6, 13, 8, 14, mean 10.25,
    #   squared deviations 18.0625+7.5625+5.0625+14.0625 = 44.75 -> 44.75/3
    k = 3
    expected = k / (k - 1) * (1 - (5 + 2.75 + 10) / 3 / (44.75 / 3))
    assert expected == pytest.approx(0.9050279329608939)
    assert cronbach_alpha(scores) == pytest.approx(expected, abs=1e-12)
    # Alpha does not change under the same affine map of every rating (grid units).
    assert cronbach_alpha((scores - 3) / 2) == pytest.approx(expected, abs=1e-12)
    # Raters who agree perfectly give alpha 1; undefined cases give None.
    same = np.array([[0.1, 0.1], [0.5, 0.5], [-0.3, -0.3]])
    assert cronbach_alpha(same) == pytest.approx(1.0)
    assert cronbach_alpha(scores[:, :1]) is None
    assert cronbach_alpha(np.ones((4, 3))) is None


def test_mean_ci_matches_scipy_t_interval() -> None:
    rng = np.random.default_rng(3)
    for n in (2, 5, 40):
        x = rng.uniform(-1, 1, n)
        got = mean_ci(x)
        lo, hi = stats.t.interval(0.95, n - 1, loc=x.mean(), scale=stats.sem(x))
        assert got["n"] == n
        assert got["mean"] == pytest.approx(x.mean())
        assert got["sd"] == pytest.approx(np.std(x, ddof=1))
        assert got["ci_low"] == pytest.approx(lo)
        assert got["ci_high"] == pytest.approx(hi)
    single = mean_ci([0.25])
    assert single["mean"] == 0.25 and single["ci_low"] is None
    assert mean_ci([])["mean"] is None


def test_mann_whitney_matches_scipy() -> None:
    rng = np.random.default_rng(4)
    x = np.round(rng.uniform(-1, 1, 23), 2)
    y = np.round(rng.uniform(-0.5, 1, 31), 2)
    ref = stats.mannwhitneyu(x, y, alternative="two-sided")
    got = mann_whitney(x, y)
    assert got == {
        "U": pytest.approx(ref.statistic),
        "p": pytest.approx(ref.pvalue),
        "n1": 23,
        "n2": 31,
    }
    assert mann_whitney(x, [])["U"] is None


def _study(rng: np.random.Generator):
    """Recorded and generated clips at three commanded levels, 5 complete raters + 1 partial."""
    clips = []
    k = 0
    for kind in ("recorded", "generated"):
        for v in (-1.0, 0.0, 1.0):
            for a in (-1.0, 1.0):
                clips.append(
                    StudyClip(
                        f"clip_{1000 + k}",
                        f"clip_{1000 + k}.mp4",
                        kind,
                        v,
                        a,
                        f"/src/{kind}{k}.bvh",
                    )
                )
                k += 1
    manifest = StudyManifest(clips=clips)
    ratings = []
    for p in range(1, 7):
        n = len(clips) if p < 6 else 4  # participant 6 stops after 4 clips
        for pos, c in enumerate(clips[:n]):
            v = float(np.clip(0.7 * c.valence + rng.normal(0, 0.3), -1, 1))
            a = float(np.clip(0.6 * c.arousal + rng.normal(0, 0.3), -1, 1))
            ratings.append(RatingRecord(p, c.clip_id, pos, v, a, 1, 1000, "t"))
    return manifest, ratings


def test_analyze_matches_reference_computations() -> None:
    manifest, ratings = _study(np.random.default_rng(5))
    clips = manifest.by_id()
    res = analyze(manifest, ratings)
    assert res["n_participants"] == 6
    assert res["n_complete_participants"] == 5
    assert res["n_ratings"] == len(ratings)

    for dim in ("valence", "arousal"):
        # Per commanded level and kind: mean and 95% CI as scipy computes them.
        rows = res["levels"][dim]
        seen = set()
        for row in rows:
            x = np.array(
                [
                    getattr(r, dim)
                    for r in ratings
                    if clips[r.clip_id].source_kind == row["kind"]
                    and getattr(clips[r.clip_id], dim) == row["level"]
                ]
            )
            assert row["n"] == x.size > 1
            assert row["mean"] == pytest.approx(x.mean())
            lo, hi = stats.t.interval(0.95, x.size - 1, loc=x.mean(), scale=stats.sem(x))
            assert (row["ci_low"], row["ci_high"]) == (pytest.approx(lo), pytest.approx(hi))
            seen.add((row["kind"], row["level"]))
        expected_levels = {-1.0, 1.0} if dim == "arousal" else {-1.0, 0.0, 1.0}
        assert seen == {(k, lv) for k in ("recorded", "generated") for lv in expected_levels}

        # Mann-Whitney U over all ratings of the dimension, recorded vs generated.
        rec = [getattr(r, dim) for r in ratings if clips[r.clip_id].source_kind == "recorded"]
        gen = [getattr(r, dim) for r in ratings if clips[r.clip_id].source_kind == "generated"]
        ref = stats.mannwhitneyu(rec, gen, alternative="two-sided")
        mw = res["mann_whitney"][dim]
        assert (mw["n1"], mw["n2"]) == (len(rec), len(gen))
        assert mw["U"] == pytest.approx(ref.statistic)
        assert mw["p"] == pytest.approx(ref.pvalue)
        assert len(mw["per_level"]) == len(expected_levels)

        # Cronbach's alpha over the 5 complete raters (participant 6 is left out).
        ids = [c.clip_id for c in manifest.clips]
        mat = np.array(
            [
                [
                    next(getattr(r, dim) for r in ratings if r.participant == p and r.clip_id == c)
                    for p in range(1, 6)
                ]
                for c in ids
            ]
        )
        k = mat.shape[1]
        by_hand = k / (k - 1) * (1 - mat.var(axis=0, ddof=1).sum() / mat.sum(1).var(ddof=1))
        got = res["cronbach_alpha"][dim]["all"]
        assert got["n_raters"] == 5 and got["n_clips"] == len(ids)
        assert got["alpha"] == pytest.approx(by_hand)
        assert res["cronbach_alpha"][dim]["recorded"]["n_clips"] == 6

    # Per-clip table.
    for row in res["clips"]:
        x = [r.valence for r in ratings if r.clip_id == row["clip_id"]]
        assert row["n"] == len(x)
        assert row["mean_valence"] == pytest.approx(np.mean(x))
        assert row["sd_valence"] == pytest.approx(np.std(x, ddof=1))
    # Commanded valence is perceived: the high level is rated above the low one.
    mean_of = {(r["kind"], r["level"]): r["mean"] for r in res["levels"]["valence"]}
    assert mean_of[("recorded", 1.0)] > mean_of[("recorded", -1.0)] + 0.5


def test_report_files_are_self_contained(tmp_path) -> None:
    manifest, ratings = _study(np.random.default_rng(6))
    paths = write_analysis(tmp_path, manifest, ratings)
    data = json.loads(
        paths["json"].read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}")
    )
    assert data["n_ratings"] == len(ratings)
    Image.open(paths["figure"]).verify()
    html = paths["html"].read_text()
    srcs = re.findall(r"src=['\"]([^'\"]+)['\"]", html)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    png = base64.b64decode(srcs[0].split(",", 1)[1])
    assert Image.open(io.BytesIO(png)).size[0] > 300
    assert "http://" not in html and "https://" not in html and "<link" not in html
    assert "Mann-Whitney" in html and "Cronbach" in html
    assert paths["per_clip"].read_text().count("\n") == len(manifest.clips) + 1
    assert html_report(data, png).startswith("<!DOCTYPE html>")
    assert not math.isnan(data["cronbach_alpha"]["valence"]["all"]["alpha"])
