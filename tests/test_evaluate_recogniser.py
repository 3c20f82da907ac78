"""The affect recogniser: held-out accuracy on recorded Bandai takes, persistence, guards."""

from __future__ import annotations

import numpy as np
import pytest

from affectmotion.affect import level_of, levels_of, zone_code, zone_of
from affectmotion.corpus import load_corpus
from affectmotion.errors import CheckpointError, ConfigError
from affectmotion.evaluate.recogniser import (
    AffectRecogniser,
    fit_logistic,
    group_folds,
    held_out,
    train_recogniser,
    zone_weights,
)
from affectmotion.evaluate.scoring import affect_scores, held_out_summary
from affectmotion.evaluate.table import featurise


@pytest.fixture(scope="module")
def table(data_root):
    return featurise(load_corpus("bandai-walk", data_root, labelled_only=True))


@pytest.fixture(scope="module")
def heldout(table):
    return held_out(table, np.random.default_rng(0))


def test_held_out_folds_never_share_a_take(table, heldout):
    groups = np.asarray(table.window_groups)
    for g in np.unique(groups):
        assert len(np.unique(heldout.folds[groups == g])) == 1, g
    # both dataset-1 takes (the only valence-varying data) are tested, in different folds
    d1 = [g for g in np.unique(groups) if g.startswith("bandai-1")]
    assert len(d1) == 2
    assert len({int(heldout.folds[groups == g][0]) for g in d1}) == 2


def test_arousal_is_recognised_on_held_out_takes(heldout):
    s = held_out_summary(heldout)["clips"]
    a, v = s["arousal"], s["valence"]
    print(
        f"\nheld-out bandai-walk clips: arousal acc {a['accuracy']:.3f} (balanced "
        f"{a['balanced_accuracy']:.3f}, chance {a['chance']:.3f}, rho {a['spearman']:.3f}); "
        f"valence acc {v['accuracy']:.3f} (balanced {v['balanced_accuracy']:.3f}, "
        f"rho {v['spearman']:.3f}); zone {s['zone']['accuracy']:.3f}"
    )
    assert a["balanced_accuracy"] > 0.7 > 2 * a["chance"]
    assert a["spearman"] > 0.7
    assert v["balanced_accuracy"] > v["chance"]
    # dataset-1 alone (two takes of each of the eight styles): arousal still above chance
    ds1 = np.array([n.startswith("dataset-1") for n in heldout.clip_ids])
    s1 = affect_scores(heldout.clip_true[ds1], heldout.clip_values[ds1], heldout.clip_levels[ds1])
    print(
        f"dataset-1 only ({ds1.sum()} clips): arousal acc {s1['arousal']['accuracy']:.3f}, "
        f"valence acc {s1['valence']['accuracy']:.3f}, zone {s1['zone']['accuracy']:.3f}"
    )
    assert s1["arousal"]["accuracy"] > 0.5


def test_save_load_roundtrip(table, tmp_path):
    rec = train_recogniser(table)
    path = rec.save(tmp_path / "rec.npz")
    back = AffectRecogniser.load(path)
    x = table.x[:50]
    np.testing.assert_array_equal(back.predict_values(x), rec.predict_values(x))
    np.testing.assert_array_equal(back.predict_level_proba(x), rec.predict_level_proba(x))
    assert back.feature_names == rec.feature_names and back.settings == rec.settings
    # the training data are recognised well (a fitted model, not a constant)
    levels = rec.predict_levels(table.x)
    assert np.mean(levels[:, 1] == levels_of(table.window_y[:, 1])) > 0.8
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(CheckpointError, match="not a recogniser"):
        AffectRecogniser.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError):
        AffectRecogniser.load(tmp_path / "junk.npz")


def test_guards(table):
    lab = table.labelled()
    y = lab.window_y.copy()
    y[:, 0] = 0.0
    with pytest.raises(ConfigError, match="valence"):
        AffectRecogniser().fit(lab.x, y)
    rec = AffectRecogniser()
    with pytest.raises(RuntimeError, match="not fitted"):  # a programming error, not a user's
        rec.predict_values(lab.x)
    rec.fit(lab.x, lab.window_y)
    with pytest.raises(ValueError, match="features"):
        rec.predict_values(lab.x[:, :5])
    with pytest.raises(ValueError, match="no windows"):
        rec.rate_clip(lab.x[:0])


def test_zone_weights_and_group_folds():
    levels = np.array([[0, 0]] * 90 + [[1, 1]] * 10)
    w = zone_weights(levels)
    assert w[:90].sum() == pytest.approx(w[90:].sum())
    assert w.mean() == pytest.approx(1.0)
    groups = [f"g{i // 5}" for i in range(100)]
    strata = ["a" if i < 50 else "b" for i in range(100)]
    folds = group_folds(groups, 5, np.random.default_rng(1), strata)
    for g in set(groups):
        assert len({folds[i] for i in range(100) if groups[i] == g}) == 1
    # each stratum (5 groups of "a", 5 of "b") is spread over all five folds
    assert set(folds[:50]) == set(range(5)) and set(folds[50:]) == set(range(5))


def test_logistic_separates_and_never_predicts_an_absent_class():
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.normal(-3, 1, (40, 2)), rng.normal(3, 1, (40, 2))])
    labels = np.array([0] * 40 + [2] * 40)  # class 1 absent
    coef, b = fit_logistic(x, labels, np.ones(80), 1e-3)
    pred = np.argmax(x @ coef + b, axis=1)
    assert np.mean(pred == labels) > 0.97
    assert not np.any(pred == 1)


def test_vectorised_levels_and_zone_codes_agree_with_the_scalar_ones():
    values = np.array([[-2.0, -0.34], [-1 / 3, 0.0], [1 / 3, 0.34], [np.nan, 5.0]])
    levels = levels_of(values)
    assert levels.dtype == np.int64 and levels.shape == values.shape
    assert levels.tolist() == [[level_of(v) for v in row] for row in values]
    for (v, a), (lv, la) in zip(values, levels, strict=True):
        assert zone_code(lv, la) == zone_of(v, a)
    assert zone_code(np.int64(1), -1) == "HVLA"
