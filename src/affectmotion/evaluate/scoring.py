"""Scoring sets of clips against the recordings: affect recognised against commanded, and motion
quality (feature-space distances, NPSS, kinematic histograms, foot skating), overall and per zone.

The recorded side of every comparison is a :class:`Reference` (:func:`build_reference`): the
corpus's labelled windows, the recogniser trained on them and its out-of-fold predictions.
:func:`score_clips` scores a candidate set (generated clips, a baseline's, any files);
:func:`score_recorded` scores the recordings themselves the same way (the ideal each figure can
reach).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from affectmotion.affect import ZONES, levels_of, zone_code
from affectmotion.errors import ConfigError
from affectmotion.evaluate import metrics as M
from affectmotion.evaluate import smoothness as S
from affectmotion.evaluate.body import Body
from affectmotion.evaluate.features import FEATURE_NAMES
from affectmotion.evaluate.recogniser import (
    LEVELS,
    AffectRecogniser,
    HeldOut,
    held_out,
    train_recogniser,
)
from affectmotion.evaluate.table import ClipFeatures, LabelledMotion, featurise, window_coordinates


def affect_scores(
    true: np.ndarray, pred_values: np.ndarray, pred_levels: np.ndarray, n_zones: int = 9
) -> dict[str, object]:
    """Accuracy (plain and balanced), chance, confusion, Spearman and MAE per dimension, and zone
    accuracy, for clip-level true values ``(C, 2)`` against predictions. Chance is a uniform
    guess among the 3 levels and among the ``n_zones`` zones the recogniser was trained on."""
    out: dict[str, object] = {}
    tl = levels_of(true)
    for d, dim in enumerate(("valence", "arousal")):
        out[dim] = {
            "accuracy": M.accuracy(tl[:, d], pred_levels[:, d]),
            "balanced_accuracy": M.balanced_accuracy(tl[:, d], pred_levels[:, d]),
            "chance": 1.0 / 3.0,
            "confusion": M.confusion_matrix(tl[:, d], pred_levels[:, d], LEVELS).tolist(),
            "recall": {
                name: M.accuracy(pred_levels[tl[:, d] == lev, d], tl[tl[:, d] == lev, d])
                for lev, name in zip(LEVELS, ("low", "neutral", "high"), strict=True)
            },
            "spearman": M.spearman(true[:, d], pred_values[:, d]),
            "mae": M.mae(true[:, d], pred_values[:, d]),
            "n": len(tl),
        }
    tz = [zone_code(*r) for r in tl]
    pz = [zone_code(*r) for r in pred_levels]
    out["zone"] = {"accuracy": M.accuracy(tz, pz), "chance": 1.0 / max(1, n_zones)}
    return out


def held_out_summary(ho: HeldOut) -> dict[str, object]:
    """Clip-level scores of a held-out evaluation."""
    n_zones = len({zone_code(*lv) for lv in levels_of(ho.clip_true)})
    clip = affect_scores(ho.clip_true, ho.clip_values, ho.clip_levels, n_zones)
    return {"clips": clip, "n_clips": len(ho.clip_ids), "n_windows": len(ho.window_values)}


NPSS_PAIRS = 200
DIVERSITY_PAIRS = 200


@dataclass
class Reference:
    """The recorded side of every comparison: the corpus's windows, the recogniser trained on
    all of them, its out-of-fold predictions, the feature standardisation and histogram bins."""

    corpus: str
    table: ClipFeatures
    recogniser: AffectRecogniser
    held: HeldOut
    mean: np.ndarray
    std: np.ndarray
    edges: dict[str, np.ndarray]

    @property
    def n_zones(self) -> int:
        """Number of zones the recordings (and so the recogniser) cover."""
        return len({z for z in self.table.zones if z})

    def z(self, x: np.ndarray) -> np.ndarray:
        """Features standardised by the recordings' mean and std."""
        return (np.asarray(x, float) - self.mean) / self.std

    def hist_counts(self, body: Body, key: str) -> np.ndarray:
        """Histogram counts of a body's acceleration or jerk magnitudes (``key``) on the
        recordings' bins (kept with the body)."""
        edges = self.edges[key]

        def counts() -> np.ndarray:
            mags = M.kinematic_magnitudes(body, {"acceleration": 2, "jerk": 3}[key])
            return np.histogram(mags, bins=edges)[0].astype(np.float64)

        return body.cached(("hist", key, id(edges)), counts)


def build_reference(
    clips: Sequence[LabelledMotion],
    rng: np.random.Generator,
    corpus: str = "",
    recogniser: AffectRecogniser | None = None,
    progress: bool = False,
) -> Reference:
    """Featurise the labelled recorded clips, train (or take) the recogniser, cross-validate it."""
    table = featurise(clips, progress=progress, desc="recorded features").labelled()
    if table.n_clips < 2 or len(table.x) < 4:
        raise ConfigError(f"corpus {corpus!r} has too few labelled clips to evaluate against")
    rec = recogniser if recogniser is not None else train_recogniser(table)
    if rec.feature_names and list(rec.feature_names) != list(FEATURE_NAMES):
        raise ConfigError("the recogniser was trained on other features than this version computes")
    ho = held_out(table, rng)
    mean = table.x.mean(axis=0)
    std = np.maximum(table.x.std(axis=0), 1e-9)
    acc = np.concatenate([M.kinematic_magnitudes(b, 2) for b in table.bodies])
    jerk = np.concatenate([M.kinematic_magnitudes(b, 3) for b in table.bodies])
    edges = {"acceleration": M.histogram_edges(acc), "jerk": M.histogram_edges(jerk)}
    return Reference(corpus, table, rec, ho, mean, std, edges)


def _pairs_npss(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, n: int) -> float:
    if len(a) == 0 or len(b) == 0 or a.shape[1:] != b.shape[1:]:
        return float("nan")
    i = rng.integers(len(a), size=n)
    j = rng.integers(len(b), size=n)
    return M.npss(a[i], b[j])


@dataclass
class _ClipSet:
    """Some clips of a table: their window features, bodies and window coordinates."""

    x: np.ndarray
    bodies: list[Body]
    coords: np.ndarray


@dataclass
class _Windows:
    """A table with the body-frame coordinates of its full windows and the clip of each."""

    table: ClipFeatures
    coords: np.ndarray
    coord_clip: np.ndarray

    @classmethod
    def of(cls, table: ClipFeatures) -> _Windows:
        return cls(table, *window_coordinates(table))

    def clips(self, clips: Sequence[int]) -> _ClipSet:
        """The clips ``clips`` of the table."""
        t = self.table
        return _ClipSet(
            t.x[np.isin(t.clip, clips)],
            [t.bodies[c] for c in clips],
            self.coords[np.isin(self.coord_clip, clips)],
        )


def _quality(ref: Reference, a: _ClipSet, b: _ClipSet, rng: np.random.Generator) -> dict:
    """Distances between a candidate set (a) and a recorded set (b)."""
    za, zb = ref.z(a.x), ref.z(b.x)
    enough = len(za) >= 2 and len(zb) >= 2  # the distances need two samples a side
    out = {
        "fid": float(M.frechet_distance(za, zb)) if enough else np.nan,
        "kid": float(M.kernel_distance(za, zb)) if enough else np.nan,
        "npss": _pairs_npss(a.coords, b.coords, rng, NPSS_PAIRS),
    }
    for key in ("acceleration", "jerk"):
        if a.bodies and b.bodies:
            ha = sum(ref.hist_counts(body, key) for body in a.bodies)
            hb = sum(ref.hist_counts(body, key) for body in b.bodies)
            out[f"hellinger_{key}"] = M.hellinger(ha, hb)
        else:
            out[f"hellinger_{key}"] = float("nan")
    return out


def _clip_means(table: ClipFeatures, z: np.ndarray) -> np.ndarray:
    rows = [
        z[table.clip == c].mean(axis=0) for c in range(table.n_clips) if np.any(table.clip == c)
    ]
    return np.asarray(rows) if rows else np.zeros((0, z.shape[1]))


def seed_variety(ref: Reference, pairs: ClipFeatures) -> float:
    """Mean distance, in the recordings' standardised feature space, between the two clips of
    each pair (consecutive clips continuing one seed window, see
    :func:`~affectmotion.evaluate.generation.seed_pairs`): 0 for a model that makes the same
    clip from the same start."""
    z = ref.z(pairs.x)
    dists = []
    for c in range(0, pairs.n_clips - 1, 2):
        a, b = pairs.clip == c, pairs.clip == c + 1
        if a.any() and b.any():
            dists.append(float(np.linalg.norm(z[a].mean(axis=0) - z[b].mean(axis=0))))
    return float(np.mean(dists)) if dists else float("nan")


def _skating(skate: Sequence[M.FootSkate]) -> dict[str, float]:
    """The mean foot-skating figures of a set's clips."""
    return {
        "ratio": float(np.mean([s.ratio for s in skate])),
        "mean_speed": float(np.mean([s.mean_speed for s in skate])),
        "weighted": float(np.mean([s.weighted for s in skate])),
    }


def _clip_skating(body: Body) -> M.FootSkate:
    """A clip's foot skating, worked out once per body."""
    return body.cached("foot_skating", lambda: M.foot_skating(body))


def _motion_quality(cand: Sequence[Body], rec: Sequence[Body]) -> dict[str, float]:
    """Jerk, jerk ratio, skating ratio and stalled share of clips ``cand`` against the
    recordings ``rec`` of the same zone (:mod:`~affectmotion.evaluate.smoothness`)."""
    jerk, rec_speed = S.mean_jerk(cand), S.mean_joint_speed(rec)
    return {
        "jerk": jerk,
        "jerk_ratio": S.ratio(jerk, S.mean_jerk(rec)),
        "skating_ratio": _skating_ratio(cand, rec),
        "stalled_share": S.stalled_share(cand, rec_speed),
        "joint_speed_ratio": S.ratio(S.mean_joint_speed(cand), rec_speed),
    }


def _skating_ratio(cand: Sequence[Body], rec: Sequence[Body]) -> float:
    """The clips' mean foot-skating ratio over the recordings'."""
    mean = [float(np.mean([_clip_skating(b).ratio for b in bodies])) for bodies in (cand, rec)]
    return S.ratio(*mean)


def _overall_motion_quality(per_zone: Mapping[str, Mapping]) -> dict[str, float]:
    """Mean and worst of the zones' motion-quality ratios (zones with recordings only; the
    callers replace the mean skating ratio with the pooled one)."""
    zones = [e for e in per_zone.values() if "jerk_ratio" in e]
    out: dict[str, float] = {"zones": float(len(zones))}
    for key in ("jerk_ratio", "skating_ratio", "stalled_share", "joint_speed_ratio"):
        vals = [float(e[key]) for e in zones if np.isfinite(e[key])]
        out[key] = float(np.mean(vals)) if vals else float("nan")
        out[f"{key}_max"] = float(np.max(vals)) if vals else float("nan")
    return out


def _fig7(true: np.ndarray, pred: np.ndarray) -> dict[str, list[dict]]:
    """Mean recognised value (95% CI) per commanded level, per dimension."""
    out: dict[str, list[dict]] = {}
    tl = levels_of(true)
    for d, dim in enumerate(("valence", "arousal")):
        rows = []
        for lev in LEVELS:
            sel = tl[:, d] == lev
            m, lo, hi = M.mean_ci(pred[sel, d])
            rows.append({"level": lev, "n": int(sel.sum()), "mean": m, "lo": lo, "hi": hi})
        out[dim] = rows
    return out


def _zone_confusion(true_zones: Sequence[str], pred_zones: Sequence[str]) -> list[list[int]]:
    return M.confusion_matrix(list(true_zones), list(pred_zones), ZONES).tolist()


def score_clips(
    ref: Reference,
    cand: ClipFeatures,
    rng: np.random.Generator,
    name: str = "generated",
    progress: bool = False,
) -> dict[str, object]:
    """Score a labelled candidate set (generated clips, another model's output, recordings)
    against the recordings, zone by zone; ``cand.y`` holds the commanded valence/arousal."""
    keep = [c for c in range(cand.n_clips) if np.any(cand.clip == c)]
    dropped = [cand.names[c] for c in range(cand.n_clips) if c not in keep]
    cand = cand.subset(keep)
    if cand.n_clips == 0:
        raise ConfigError(
            f"{name}: no clip can be scored ({len(dropped)} shorter than a feature window, "
            f"{len(cand.invalid)} with non-finite positions)"
        )
    labelled = np.all(np.isfinite(cand.y), axis=1)
    values = np.zeros((cand.n_clips, 2))
    proba = np.zeros((cand.n_clips, 2, 3))
    for c in range(cand.n_clips):
        values[c], proba[c] = ref.recogniser.rate_clip(cand.x[cand.clip == c])
    levels = proba.argmax(axis=2) - 1
    pred_zones = [zone_code(*lv) for lv in levels]
    skate = [
        _clip_skating(b)
        for b in tqdm(cand.bodies, f"{name}: foot skating", disable=not progress, leave=False)
    ]
    cw = _Windows.of(cand)
    rec = ref.table
    rw = _Windows.of(rec)
    ho_by_name = dict(zip(ref.held.clip_ids.tolist(), ref.held.clip_values, strict=True))
    rec_pred = np.array([ho_by_name[n] for n in rec.names])

    clips_out = []
    for c in range(cand.n_clips):
        clips_out.append(
            {
                "name": cand.names[c],
                "commanded": [None if not np.isfinite(v) else float(v) for v in cand.y[c]],
                "commanded_zone": cand.zones[c],
                "recognised": values[c].tolist(),
                "recognised_levels": levels[c].tolist(),
                "recognised_zone": pred_zones[c],
                "level_proba": proba[c].tolist(),
                "foot_skating": skate[c].ratio,
                "windows": int(np.sum(cand.clip == c)),
            }
        )
    result: dict[str, object] = {"name": name, "n_clips": cand.n_clips, "clips": clips_out}
    if dropped:
        result["too_short"] = dropped
    if cand.invalid:
        result["diverged"] = list(cand.invalid)
    ref_kinds = {b.roles.kind for b in rec.bodies}
    other = sorted({b.roles.kind for b in cand.bodies} - ref_kinds)
    if other:
        result.setdefault("notes", []).append(
            f"skeleton {', '.join(other)} differs from the recordings' "
            f"({', '.join(sorted(ref_kinds))}): features are in metres and relative to body "
            "size, but expect a shift in recognition and distances"
        )
    result["valid_fraction"] = cand.n_clips / (cand.n_clips + len(cand.invalid) + len(dropped))
    result["foot_skating"] = _skating(skate)
    zc = ref.z(cand.x)
    clip_feat = _clip_means(cand, zc)
    result["diversity"] = M.diversity(clip_feat, DIVERSITY_PAIRS, rng)
    if labelled.any():
        lab = np.flatnonzero(labelled)
        result["affect"] = affect_scores(cand.y[lab], values[lab], levels[lab], ref.n_zones)
        result["zone_confusion"] = _zone_confusion(
            [cand.zones[i] for i in lab], [pred_zones[i] for i in lab]
        )
        result["fig7"] = _fig7(cand.y[lab], values[lab])
        result["multimodality"] = M.multimodality(
            clip_feat[lab], [cand.zones[i] for i in lab], DIVERSITY_PAIRS, rng
        )
    # overall distances: labelled clips only of the zones the recordings have (a commanded
    # zone without recordings, e.g. HVLA, has nothing to be compared with); unlabelled: all
    rec_zones = {z for z in rec.zones if z}
    if labelled.any():
        use = [c for c in range(cand.n_clips) if cand.zones[c] in rec_zones]
        rz_all = [c for c in range(rec.n_clips) if rec.zones[c] in set(cand.zones)]
    else:
        use, rz_all = list(range(cand.n_clips)), list(range(rec.n_clips))
    if use:
        result["overall"] = _quality(ref, cw.clips(use), rw.clips(rz_all), rng)
        result["overall"]["clips"] = len(use)
    per_zone = {}
    zones_present = sorted({z for z in [*cand.zones, *cand.invalid_zones] if z}, key=ZONES.index)
    for zone in zones_present:
        cz = [c for c in range(cand.n_clips) if cand.zones[c] == zone]
        rz = [c for c in range(rec.n_clips) if rec.zones[c] == zone]
        n_bad = sum(1 for z in cand.invalid_zones if z == zone)
        if not cz:
            per_zone[zone] = {"n_clips": 0, "diverged": n_bad, "recorded_clips": len(rz)}
            continue
        entry: dict[str, object] = {
            "n_clips": len(cz),
            "diverged": n_bad,
            "recorded_clips": len(rz),
            "zone_accuracy": M.accuracy([zone] * len(cz), [pred_zones[c] for c in cz]),
            "recognised_mean": values[cz].mean(axis=0).tolist(),
            "foot_skating": float(np.mean([skate[c].ratio for c in cz])),
        }
        for d, dim in enumerate(("valence", "arousal")):
            entry[f"{dim}_level_accuracy"] = M.accuracy(levels_of(cand.y[cz, d]), levels[cz, d])
        if rz:
            mw = {}
            for d, dim in enumerate(("valence", "arousal")):
                mw[dim] = M.mann_whitney_u(rec_pred[rz, d], values[cz, d]).to_dict()
            entry["mann_whitney"] = mw
            entry.update(_quality(ref, cw.clips(cz), rw.clips(rz), rng))
            entry.update(_motion_quality([cand.bodies[c] for c in cz], [rec.bodies[c] for c in rz]))
        else:
            entry["note"] = "no recording of this zone: only the recognised affect is scored"
        per_zone[zone] = entry
    result["per_zone"] = per_zone
    if labelled.any():
        mq = _overall_motion_quality(per_zone)
        if use:  # skating pooled over the zones: one zone's recordings rarely skate at all
            mq["skating_ratio"] = _skating_ratio(
                [cand.bodies[c] for c in use], [rec.bodies[c] for c in rz_all]
            )
        result["motion_quality"] = mq
    else:  # unlabelled clips: against all the recordings
        result["motion_quality"] = _motion_quality(cand.bodies, rec.bodies)
    return result


def score_recorded(ref: Reference, rng: np.random.Generator) -> dict[str, object]:
    """The recordings scored like a candidate set: affect from the held-out predictions, quality
    as one half of each zone's takes against the other half (the ideal each metric can reach)."""
    rec = ref.table
    ho_by_name = {n: i for i, n in enumerate(ref.held.clip_ids.tolist())}
    order = [ho_by_name[n] for n in rec.names]
    values = ref.held.clip_values[order]
    levels = ref.held.clip_levels[order]
    pred_zones = [zone_code(*lv) for lv in levels]
    skate = [_clip_skating(b) for b in rec.bodies]
    zc = ref.z(rec.x)
    clip_feat = _clip_means(rec, zc)
    rw = _Windows.of(rec)
    result: dict[str, object] = {
        "name": "recorded (held-out)",
        "n_clips": rec.n_clips,
        "affect": affect_scores(rec.y, values, levels, ref.n_zones),
        "zone_confusion": _zone_confusion(rec.zones, pred_zones),
        "fig7": _fig7(rec.y, values),
        "foot_skating": _skating(skate),
        "diversity": M.diversity(clip_feat, DIVERSITY_PAIRS, rng),
        "multimodality": M.multimodality(clip_feat, rec.zones, DIVERSITY_PAIRS, rng),
    }
    halves_a, halves_b = [], []
    per_zone = {}
    for zone in sorted({z for z in rec.zones if z}, key=ZONES.index):
        rz = [c for c in range(rec.n_clips) if rec.zones[c] == zone]
        groups = sorted({rec.groups[c] for c in rz})
        entry: dict[str, object] = {
            "n_clips": len(rz),
            "zone_accuracy": M.accuracy([zone] * len(rz), [pred_zones[c] for c in rz]),
            "recognised_mean": values[rz].mean(axis=0).tolist(),
            "foot_skating": float(np.mean([skate[c].ratio for c in rz])),
        }
        if len(groups) >= 2:
            perm = rng.permutation(len(groups))
            first = {groups[i] for i in perm[: len(groups) // 2]}
            a = [c for c in rz if rec.groups[c] in first]
            b = [c for c in rz if rec.groups[c] not in first]
            halves_a += a
            halves_b += b
            entry.update(_quality(ref, rw.clips(a), rw.clips(b), rng))
            entry.update(_motion_quality([rec.bodies[c] for c in a], [rec.bodies[c] for c in b]))
            entry["split"] = f"{len(a)} vs {len(b)} clips (takes split in halves)"
        per_zone[zone] = entry
    result["per_zone"] = per_zone
    result["motion_quality"] = _overall_motion_quality(per_zone)
    if halves_a and halves_b:
        result["motion_quality"]["skating_ratio"] = _skating_ratio(
            [rec.bodies[c] for c in halves_a], [rec.bodies[c] for c in halves_b]
        )
        result["overall"] = _quality(ref, rw.clips(halves_a), rw.clips(halves_b), rng)
    return result
