"""Evaluation protocols: featurise labelled clips, train the recogniser, score clip sets.

:func:`featurise` turns clips (corpus :class:`~affectmotion.corpus.Clip` objects or bare motions
with labels) into a :class:`ClipFeatures` table: one row per window, with the clip, group and
labels of each. The recogniser is trained on recorded clips only (:func:`train_recogniser`); its
held-out accuracy (:func:`held_out_summary`) is the ceiling any generated set is compared with.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from affectmotion.errors import ConfigError
from affectmotion.evaluate import metrics as M
from affectmotion.evaluate.features import (
    DEFAULT_FPS,
    FEATURE_NAMES,
    HOP_S,
    WINDOW_S,
    Body,
    to_body,
    window_features,
)
from affectmotion.evaluate.recogniser import (
    LEVELS,
    AffectRecogniser,
    HeldOut,
    cross_validate,
    level_of,
    zone_code,
)


@dataclass
class ClipFeatures:
    """Window features of a set of clips.

    Attributes:
        x: ``(N, K)`` window features.
        clip: ``(N,)`` index of each window's clip.
        names, groups, zones: per clip.
        y: ``(C, 2)`` valence and arousal per clip (NaN where unlabelled).
        bodies: per clip, the :class:`Body` (metres, common fps) the features came from.
        starts: per clip, window start frames.
    """

    x: np.ndarray
    clip: np.ndarray
    names: list[str]
    groups: list[str]
    zones: list[str | None]
    y: np.ndarray
    bodies: list[Body] = field(repr=False)
    starts: list[np.ndarray] = field(repr=False)
    window_s: float = WINDOW_S
    hop_s: float = HOP_S
    invalid: list[str] = field(default_factory=list)
    invalid_zones: list[str | None] = field(default_factory=list)

    @property
    def n_clips(self) -> int:
        return len(self.names)

    @property
    def window_y(self) -> np.ndarray:
        return self.y[self.clip]

    @property
    def window_groups(self) -> list[str]:
        return [self.groups[c] for c in self.clip]

    @property
    def window_zones(self) -> list[str | None]:
        return [self.zones[c] for c in self.clip]

    def subset(self, clips: Sequence[int]) -> ClipFeatures:
        """The table restricted to some clips (renumbered in the given order)."""
        clips = list(clips)
        rows = [np.flatnonzero(self.clip == c) for c in clips]
        new_clip = (
            np.concatenate([np.full(len(r), i, dtype=np.int64) for i, r in enumerate(rows)])
            if rows
            else np.zeros(0, dtype=np.int64)
        )
        idx = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
        return ClipFeatures(
            self.x[idx],
            new_clip,
            [self.names[c] for c in clips],
            [self.groups[c] for c in clips],
            [self.zones[c] for c in clips],
            self.y[clips] if clips else self.y[:0],
            [self.bodies[c] for c in clips],
            [self.starts[c] for c in clips],
            self.window_s,
            self.hop_s,
            list(self.invalid),
            list(self.invalid_zones),
        )

    def labelled(self) -> ClipFeatures:
        return self.subset([c for c in range(self.n_clips) if np.all(np.isfinite(self.y[c]))])


def featurise(
    clips: Sequence,
    fps: float = DEFAULT_FPS,
    units: str = "auto",
    window_s: float = WINDOW_S,
    hop_s: float = HOP_S,
    progress: bool = False,
    desc: str = "features",
) -> ClipFeatures:
    """Window features of clips (corpus ``Clip`` objects: ``.motion``, ``.labels``, ``.name``,
    ``.group``). Clips too short for a window keep their entry but contribute no rows; clips
    with non-finite positions (a diverged generation) are left out and listed in ``invalid``."""
    xs, clip_idx, names, groups, zones, ys, bodies, starts = [], [], [], [], [], [], [], []
    invalid, invalid_zones = [], []
    for c in tqdm(clips, desc, disable=not progress, leave=False):
        try:
            body = to_body(c.motion, fps, units, name=c.name)
            broken = not np.all(np.isfinite(body.positions)) or np.abs(body.positions).max() > 1e6
        except ConfigError:  # no finite frame at all: the size (and unit) is undefined
            broken = True
        if broken:
            invalid.append(c.name)
            v, a = c.labels.get("valence"), c.labels.get("arousal")
            ok = v is not None and a is not None
            invalid_zones.append(zone_code(level_of(float(v)), level_of(float(a))) if ok else None)
            continue
        wf = window_features(body, window_s, hop_s)
        xs.append(wf.values)
        clip_idx.append(np.full(len(wf.values), len(names), dtype=np.int64))
        names.append(c.name)
        groups.append(str(c.group or c.name))
        v, a = c.labels.get("valence"), c.labels.get("arousal")
        labelled = v is not None and a is not None
        ys.append([float(v), float(a)] if labelled else [np.nan, np.nan])
        zones.append(zone_code(level_of(float(v)), level_of(float(a))) if labelled else None)
        bodies.append(body)
        starts.append(wf.starts)
    k = len(FEATURE_NAMES)
    return ClipFeatures(
        np.concatenate(xs) if xs else np.zeros((0, k)),
        np.concatenate(clip_idx) if clip_idx else np.zeros(0, dtype=np.int64),
        names,
        groups,
        zones,
        np.asarray(ys, dtype=np.float64).reshape(-1, 2),
        bodies,
        starts,
        window_s,
        hop_s,
        invalid,
        invalid_zones,
    )


def train_recogniser(table: ClipFeatures, **kwargs: object) -> AffectRecogniser:
    """Fit the recogniser on the labelled windows of ``table``."""
    lab = table.labelled()
    if len(lab.x) == 0:
        raise ConfigError("no labelled windows to train the affect recogniser on")
    rec = AffectRecogniser(
        feature_names=list(FEATURE_NAMES),
        settings={"window_s": table.window_s, "hop_s": table.hop_s, "fps": DEFAULT_FPS},
        **kwargs,
    )
    return rec.fit(lab.x, lab.window_y)


def held_out(table: ClipFeatures, rng: np.random.Generator, n_folds: int = 5) -> HeldOut:
    """Grouped cross-validation of the recogniser on the labelled clips of ``table``."""
    lab = table.labelled()
    return cross_validate(
        lab.x, lab.window_y, lab.window_groups, [lab.names[c] for c in lab.clip], rng, n_folds
    )


def affect_scores(
    true: np.ndarray, pred_values: np.ndarray, pred_levels: np.ndarray, n_zones: int = 9
) -> dict[str, object]:
    """Accuracy (plain and balanced), chance, confusion, Spearman and MAE per dimension, and zone
    accuracy, for clip-level true values ``(C, 2)`` against predictions. Chance is a uniform
    guess among the 3 levels and among the ``n_zones`` zones the recogniser was trained on."""
    out: dict[str, object] = {}
    tl = level_of(true)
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
    n_zones = len({zone_code(*lv) for lv in level_of(ho.clip_true)})
    clip = affect_scores(ho.clip_true, ho.clip_values, ho.clip_levels, n_zones)
    return {"clips": clip, "n_clips": len(ho.clip_ids), "n_windows": len(ho.window_values)}


# -- scoring sets of clips against the recordings ------------------------------------------------
ZONE_ORDER = [f"{v}V{a}A" for v in "HNL" for a in "HNL"]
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


def build_reference(
    clips: Sequence,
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


def window_coordinates(table: ClipFeatures) -> tuple[np.ndarray, np.ndarray]:
    """``(W, T, D)`` body-frame role coordinates of every full-length window (for NPSS), and
    the clip of each."""
    from affectmotion.evaluate.features import body_coordinates

    win = round(table.window_s * DEFAULT_FPS)
    out, clip = [], []
    for c in range(table.n_clips):
        body = table.bodies[c]
        if body.n_frames < win:
            continue
        coords = body_coordinates(body).reshape(body.n_frames, -1)
        for s in table.starts[c]:
            if s + win <= body.n_frames:
                out.append(coords[s : s + win])
                clip.append(c)
    if not out:
        return np.zeros((0, win, 0)), np.zeros(0, dtype=np.int64)
    return np.asarray(out), np.asarray(clip, dtype=np.int64)


def _pairs_npss(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, n: int) -> float:
    if len(a) == 0 or len(b) == 0 or a.shape[1:] != b.shape[1:]:
        return float("nan")
    i = rng.integers(len(a), size=n)
    j = rng.integers(len(b), size=n)
    return M.npss(a[i], b[j])


def _safe(fn, *args: object) -> float:
    try:
        return float(fn(*args))
    except ConfigError:
        return float("nan")


@dataclass
class _ClipSet:
    """Some clips of a table: their window features, bodies and window coordinates."""

    x: np.ndarray
    bodies: list[Body]
    coords: np.ndarray


def _clip_set(
    table: ClipFeatures, coords: np.ndarray, coord_clip: np.ndarray, clips: Sequence[int]
) -> _ClipSet:
    """The clips ``clips`` of ``table`` (``coords``/``coord_clip``: its window coordinates)."""
    return _ClipSet(
        table.x[np.isin(table.clip, clips)],
        [table.bodies[c] for c in clips],
        coords[np.isin(coord_clip, clips)],
    )


def _quality(ref: Reference, a: _ClipSet, b: _ClipSet, rng: np.random.Generator) -> dict:
    """Distances between a candidate set (a) and a recorded set (b)."""
    za, zb = ref.z(a.x), ref.z(b.x)
    out = {
        "fid": _safe(M.frechet_distance, za, zb) if len(za) >= 2 and len(zb) >= 2 else np.nan,
        "kid": _safe(M.kernel_distance, za, zb) if len(za) >= 2 and len(zb) >= 2 else np.nan,
        "npss": _pairs_npss(a.coords, b.coords, rng, NPSS_PAIRS),
    }
    for key in ("acceleration", "jerk"):
        if a.bodies and b.bodies:
            ha = sum(_hist_counts(ref, body, key) for body in a.bodies)
            hb = sum(_hist_counts(ref, body, key) for body in b.bodies)
            out[f"hellinger_{key}"] = M.hellinger(ha, hb)
        else:
            out[f"hellinger_{key}"] = float("nan")
    return out


def _hist_counts(ref: Reference, body: Body, key: str) -> np.ndarray:
    """Histogram counts of one body's acceleration or jerk magnitudes on the reference's bins
    (cached on the body)."""
    tag = ("hist", key, id(ref.edges[key]))
    if tag not in body._cache:
        mags = M.kinematic_magnitudes(body, {"acceleration": 2, "jerk": 3}[key])
        body._cache[tag] = np.histogram(mags, bins=ref.edges[key])[0].astype(np.float64)
    return body._cache[tag]


def _clip_means(table: ClipFeatures, z: np.ndarray) -> np.ndarray:
    rows = [
        z[table.clip == c].mean(axis=0) for c in range(table.n_clips) if np.any(table.clip == c)
    ]
    return np.asarray(rows) if rows else np.zeros((0, z.shape[1]))


def _fig7(true: np.ndarray, pred: np.ndarray) -> dict[str, list[dict]]:
    """Mean recognised value (95% CI) per commanded level, per dimension."""
    out: dict[str, list[dict]] = {}
    tl = level_of(true)
    for d, dim in enumerate(("valence", "arousal")):
        rows = []
        for lev in LEVELS:
            sel = tl[:, d] == lev
            m, lo, hi = M.mean_ci(pred[sel, d])
            rows.append({"level": lev, "n": int(sel.sum()), "mean": m, "lo": lo, "hi": hi})
        out[dim] = rows
    return out


def _zone_confusion(true_zones: Sequence[str], pred_zones: Sequence[str]) -> list[list[int]]:
    return M.confusion_matrix(list(true_zones), list(pred_zones), ZONE_ORDER).tolist()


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
        M.foot_skating(b)
        for b in tqdm(cand.bodies, f"{name}: foot skating", disable=not progress, leave=False)
    ]
    coords, coord_clip = window_coordinates(cand)
    rec = ref.table
    rec_coords, rec_coord_clip = window_coordinates(rec)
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
    result["foot_skating"] = {
        "ratio": float(np.mean([s.ratio for s in skate])),
        "mean_speed": float(np.mean([s.mean_speed for s in skate])),
        "weighted": float(np.mean([s.weighted for s in skate])),
    }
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
        result["overall"] = _quality(
            ref,
            _clip_set(cand, coords, coord_clip, use),
            _clip_set(rec, rec_coords, rec_coord_clip, rz_all),
            rng,
        )
        result["overall"]["clips"] = len(use)
    per_zone = {}
    zones_present = sorted(
        {z for z in [*cand.zones, *cand.invalid_zones] if z}, key=ZONE_ORDER.index
    )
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
            entry[f"{dim}_level_accuracy"] = M.accuracy(level_of(cand.y[cz, d]), levels[cz, d])
        if rz:
            mw = {}
            for d, dim in enumerate(("valence", "arousal")):
                mw[dim] = M.mann_whitney_u(rec_pred[rz, d], values[cz, d]).to_dict()
            entry["mann_whitney"] = mw
            entry.update(
                _quality(
                    ref,
                    _clip_set(cand, coords, coord_clip, cz),
                    _clip_set(rec, rec_coords, rec_coord_clip, rz),
                    rng,
                )
            )
        else:
            entry["note"] = "no recording of this zone: only the recognised affect is scored"
        per_zone[zone] = entry
    result["per_zone"] = per_zone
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
    skate = [M.foot_skating(b) for b in rec.bodies]
    zc = ref.z(rec.x)
    clip_feat = _clip_means(rec, zc)
    coords, coord_clip = window_coordinates(rec)
    result: dict[str, object] = {
        "name": "recorded (held-out)",
        "n_clips": rec.n_clips,
        "affect": affect_scores(rec.y, values, levels, ref.n_zones),
        "zone_confusion": _zone_confusion(rec.zones, pred_zones),
        "fig7": _fig7(rec.y, values),
        "foot_skating": {
            "ratio": float(np.mean([s.ratio for s in skate])),
            "mean_speed": float(np.mean([s.mean_speed for s in skate])),
            "weighted": float(np.mean([s.weighted for s in skate])),
        },
        "diversity": M.diversity(clip_feat, DIVERSITY_PAIRS, rng),
        "multimodality": M.multimodality(clip_feat, rec.zones, DIVERSITY_PAIRS, rng),
    }
    halves_a, halves_b = [], []
    per_zone = {}
    for zone in sorted({z for z in rec.zones if z}, key=ZONE_ORDER.index):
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
            entry.update(
                _quality(
                    ref,
                    _clip_set(rec, coords, coord_clip, a),
                    _clip_set(rec, coords, coord_clip, b),
                    rng,
                )
            )
            entry["split"] = f"{len(a)} vs {len(b)} clips (takes split in halves)"
        per_zone[zone] = entry
    result["per_zone"] = per_zone
    if halves_a and halves_b:
        result["overall"] = _quality(
            ref,
            _clip_set(rec, coords, coord_clip, halves_a),
            _clip_set(rec, coords, coord_clip, halves_b),
            rng,
        )
    return result


# -- whole protocols ---------------------------------------------------------------------------
def set_plot_data(ref: Reference, tables: Mapping[str, ClipFeatures]) -> dict[str, dict]:
    """Raw window features and kinematic histograms per set, for the report's plots."""
    feats = {"recorded": {"x": ref.table.x, "zones": ref.table.window_zones}}
    hists = {}
    for name, bodies in [("recorded", ref.table.bodies)] + [
        (n, t.bodies) for n, t in tables.items()
    ]:
        h = {}
        for key in ("acceleration", "jerk"):
            counts = sum(_hist_counts(ref, b, key) for b in bodies)
            h[key] = {"edges": ref.edges[key], "p": counts / max(float(np.sum(counts)), 1.0)}
        hists[name] = h
    for name, t in tables.items():
        feats[name] = {"x": t.x, "zones": t.window_zones}
    return {"features": feats, "histograms": hists}


def assemble_report(
    ref: Reference,
    sets: Sequence[Mapping],
    meta: Mapping,
    transitions: Sequence[Mapping] = (),
) -> dict[str, object]:
    """The report's JSON structure: meta, warnings, recogniser ceiling, scored sets."""
    from affectmotion.evaluate.report import recogniser_warnings

    summary = held_out_summary(ref.held)
    warnings = recogniser_warnings(summary["clips"])
    for s in sets:
        warnings += [f"{s['name']}: {note}" for note in s.get("notes", [])]
        if s.get("diverged"):
            warnings.append(
                f"{s['name']}: {len(s['diverged'])} clip(s) diverged (non-finite or huge "
                "positions) and were left out of every figure"
            )
        if s.get("too_short"):
            warnings.append(
                f"{s['name']}: {len(s['too_short'])} clip(s) shorter than a feature window were "
                "left out"
            )
    return {
        "meta": dict(meta),
        "warnings": warnings,
        "recogniser": {
            "held_out": summary["clips"],
            "n_clips": summary["n_clips"],
            "n_windows": summary["n_windows"],
            "n_train_windows": int(ref.recogniser.n_train_),
            "settings": ref.recogniser.settings,
            "zones": sorted({z for z in ref.table.zones if z}, key=ZONE_ORDER.index),
        },
        "sets": list(sets),
        "transitions": list(transitions),
    }


def read_labels(path: str | Path) -> dict[str, tuple[float, float]]:
    """Commanded (or true) affect per file from a CSV with a ``file`` (or ``path``/``name``)
    column and either ``valence`` and ``arousal`` columns or a ``zone`` column (e.g. HVLA,
    meaning the zone's centre). Keys are the file names as written."""
    import csv

    from affectmotion.affect import zone_centre

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the labels ({exc})") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(lines)
    header = [h.strip().lower() for h in (reader.fieldnames or [])]
    reader.fieldnames = header
    key = next((k for k in ("file", "path", "name") if k in header), None)
    if key is None:
        raise ConfigError(f"{path}:1: the labels need a 'file' (or 'path'/'name') column")
    has_va = "valence" in header and "arousal" in header
    if not has_va and "zone" not in header:
        raise ConfigError(f"{path}:1: the labels need valence and arousal columns, or zone")
    out: dict[str, tuple[float, float]] = {}
    for line, row in enumerate(reader, start=2):
        name = (row.get(key) or "").strip()
        if not name:
            raise ConfigError(f"{path}:{line}: empty {key}")
        try:
            if has_va and (row.get("valence") or "").strip():
                v, a = float(row["valence"]), float(row["arousal"])
            else:
                v, a = zone_centre((row.get("zone") or "").strip().upper())
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{path}:{line}: bad affect label ({exc})") from None
        if not (np.isfinite(v) and np.isfinite(a)):
            raise ConfigError(f"{path}:{line}: valence and arousal must be finite numbers")
        out[name] = (v, a)
    return out


def _label_for(
    file: Path, labels: Mapping[str, tuple[float, float]], base: Path | None
) -> tuple[float, float] | None:
    candidates = [str(file), file.name, file.stem]
    if base is not None:
        with contextlib.suppress(ValueError):
            candidates.insert(1, str(file.resolve().relative_to(base.resolve())))
    for c in candidates:
        if c in labels:
            return labels[c]
    return None


def load_files(
    paths: Sequence[str | Path],
    labels: Mapping[str, tuple[float, float]] | None = None,
    labels_base: Path | None = None,
    csv_fps: float | None = None,
    skeleton: str | Path | None = None,
    progress: bool = False,
) -> list:
    """Read motion files (BVH, or position CSV with a ``.skel``) as labelled clips."""
    from affectmotion.corpus import Clip
    from affectmotion.mocap.bvh import read_bvh
    from affectmotion.mocap.positions import read_position_csv

    clips = []
    for p in tqdm(list(paths), "reading files", disable=not progress, leave=False):
        p = Path(p)
        if not p.is_file():
            raise ConfigError(f"no such file: {p}")
        if p.suffix.lower() == ".bvh":
            motion = read_bvh(p)
        elif p.suffix.lower() == ".csv":
            kwargs = {} if csv_fps is None else {"fps": csv_fps}
            motion = read_position_csv(p, skeleton, **kwargs)
        else:
            raise ConfigError(f"{p}: not a motion file (expected .bvh or a position .csv)")
        va = _label_for(p, labels, labels_base) if labels else None
        lab: dict = {"valence": None, "arousal": None}
        if va is not None:
            lab = {"valence": float(va[0]), "arousal": float(va[1])}
        clips.append(Clip(motion, lab, p.stem, group=str(p)))
    if labels:
        missing = [c.name for c in clips if c.labels["valence"] is None]
        if len(missing) == len(clips):
            raise ConfigError(
                "no file matches a row of the labels (match by path, file name or stem)"
            )
    return clips
