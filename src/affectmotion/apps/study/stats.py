"""Statistics of a perceptual study, as in the paper: means with 95% confidence intervals per
commanded level, Mann-Whitney U between recorded and generated, Cronbach's alpha across raters.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats as _st

from affectmotion.apps.study.manifest import SOURCE_KINDS, StudyManifest
from affectmotion.apps.study.storage import RatingRecord, participant_label

DIMENSIONS = ("valence", "arousal")


def _num(x: float) -> float | None:
    """A float for JSON: NaN/inf become None."""
    x = float(x)
    return x if math.isfinite(x) else None


def mean_ci(values: Sequence[float], confidence: float = 0.95) -> dict[str, Any]:
    """Mean, sample standard deviation and the t-based confidence interval of the mean."""
    x = np.asarray(values, dtype=np.float64)
    n = int(x.size)
    if n == 0:
        return {"n": 0, "mean": None, "sd": None, "ci_low": None, "ci_high": None}
    mean = float(x.mean())
    if n < 2:
        return {"n": 1, "mean": mean, "sd": None, "ci_low": None, "ci_high": None}
    sd = float(x.std(ddof=1))
    half = float(_st.t.ppf(0.5 + confidence / 2.0, n - 1)) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half}


def cronbach_alpha(scores: np.ndarray) -> float | None:
    """Cronbach's alpha of a (cases, items) matrix; here cases are clips and items raters.

    ``alpha = k / (k - 1) * (1 - sum_i var(item_i) / var(sum of items))`` with sample variances.
    None when it is undefined (fewer than 2 items or cases, or no variance in the totals).
    """
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError("cronbach_alpha needs a (cases, items) matrix")
    n_cases, k = x.shape
    if k < 2 or n_cases < 2:
        return None
    item_var = x.var(axis=0, ddof=1).sum()
    total_var = x.sum(axis=1).var(ddof=1)
    if total_var <= 0:
        return None
    return float(k / (k - 1) * (1.0 - item_var / total_var))


def mann_whitney(recorded: Sequence[float], generated: Sequence[float]) -> dict[str, Any]:
    """Two-sided Mann-Whitney U test (U of the recorded sample, p, N1, N2)."""
    x = np.asarray(recorded, dtype=np.float64)
    y = np.asarray(generated, dtype=np.float64)
    out: dict[str, Any] = {"U": None, "p": None, "n1": int(x.size), "n2": int(y.size)}
    if x.size and y.size:
        res = _st.mannwhitneyu(x, y, alternative="two-sided")
        out["U"] = _num(res.statistic)
        out["p"] = _num(res.pvalue)
    return out


def level_key(value: float) -> float:
    """Commanded levels are grouped after rounding to 3 decimals."""
    return round(float(value), 3)


def rating_matrix(
    ratings: Sequence[RatingRecord], clip_ids: Sequence[str], dimension: str
) -> tuple[np.ndarray, list[int]]:
    """(clips, raters) matrix of one dimension over the raters who rated every clip given."""
    wanted = list(clip_ids)
    per: dict[int, dict[str, float]] = defaultdict(dict)
    for r in ratings:
        per[r.participant][r.clip_id] = getattr(r, dimension)
    raters = sorted(p for p, got in per.items() if all(c in got for c in wanted))
    mat = np.array([[per[p][c] for p in raters] for c in wanted], dtype=np.float64)
    return mat.reshape(len(wanted), len(raters)), raters


def analyze(manifest: StudyManifest, ratings: Sequence[RatingRecord]) -> dict[str, Any]:
    """All statistics of a study, as a JSON-able dict (see the module docstring)."""
    clips = manifest.by_id()
    ratings = [r for r in ratings if r.clip_id in clips]
    participants = sorted({r.participant for r in ratings})
    complete = [
        p
        for p in participants
        if sum(1 for r in ratings if r.participant == p) == len(manifest.clips)
    ]
    result: dict[str, Any] = {
        "n_clips": len(manifest.clips),
        "n_clips_by_kind": {
            k: sum(1 for c in manifest.clips if c.source_kind == k) for k in SOURCE_KINDS
        },
        "n_participants": len(participants),
        "n_complete_participants": len(complete),
        "n_ratings": len(ratings),
        "confidence": 0.95,
    }

    # Mean perceived rating per commanded level, per source kind.
    levels: dict[str, list[dict[str, Any]]] = {}
    for dim in DIMENSIONS:
        groups: dict[tuple[str, float], list[float]] = defaultdict(list)
        for r in ratings:
            clip = clips[r.clip_id]
            commanded = getattr(clip, dim)
            if commanded is None:
                continue
            groups[(clip.source_kind, level_key(commanded))].append(getattr(r, dim))
        rows = []
        for (kind, level), values in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0])):
            rows.append({"kind": kind, "level": level, **mean_ci(values)})
        levels[dim] = rows
    result["levels"] = levels

    # Mann-Whitney U, recorded vs generated, per dimension (all ratings) and per level.
    mw: dict[str, Any] = {}
    for dim in DIMENSIONS:
        rec = [getattr(r, dim) for r in ratings if clips[r.clip_id].source_kind == "recorded"]
        gen = [getattr(r, dim) for r in ratings if clips[r.clip_id].source_kind == "generated"]
        per_level = []
        level_values = sorted(
            {level_key(getattr(c, dim)) for c in manifest.clips if getattr(c, dim) is not None}
        )
        for level in level_values:

            def at(kind: str, level: float = level, dim: str = dim) -> list[float]:
                return [
                    getattr(r, dim)
                    for r in ratings
                    if clips[r.clip_id].source_kind == kind
                    and getattr(clips[r.clip_id], dim) is not None
                    and level_key(getattr(clips[r.clip_id], dim)) == level
                ]

            test = mann_whitney(at("recorded"), at("generated"))
            if test["n1"] and test["n2"]:
                per_level.append({"level": level, **test})
        mw[dim] = {**mann_whitney(rec, gen), "per_level": per_level}
    result["mann_whitney"] = mw

    # Cronbach's alpha: raters as items, clips as cases.
    alpha: dict[str, Any] = {}
    for dim in DIMENSIONS:
        alpha[dim] = {}
        subsets = {"all": [c.clip_id for c in manifest.clips]}
        for kind in SOURCE_KINDS:
            subsets[kind] = [c.clip_id for c in manifest.clips if c.source_kind == kind]
        for name, ids in subsets.items():
            if not ids:
                continue
            mat, raters = rating_matrix(ratings, ids, dim)
            alpha[dim][name] = {
                "alpha": cronbach_alpha(mat),
                "n_raters": len(raters),
                "n_clips": len(ids),
            }
    result["cronbach_alpha"] = alpha

    # Per-clip table.
    per_clip = []
    by_clip: dict[str, list[RatingRecord]] = defaultdict(list)
    for r in ratings:
        by_clip[r.clip_id].append(r)
    for clip in manifest.clips:
        rs = by_clip.get(clip.clip_id, [])
        row: dict[str, Any] = {
            "clip_id": clip.clip_id,
            "source_kind": clip.source_kind,
            "commanded_valence": clip.valence,
            "commanded_arousal": clip.arousal,
            "n": len(rs),
            "original_path": clip.original_path,
        }
        for dim in DIMENSIONS:
            s = mean_ci([getattr(r, dim) for r in rs])
            row[f"mean_{dim}"] = s["mean"]
            row[f"sd_{dim}"] = s["sd"]
            row[f"ci_low_{dim}"] = s["ci_low"]
            row[f"ci_high_{dim}"] = s["ci_high"]
        per_clip.append(row)
    result["clips"] = per_clip
    result["participants"] = [participant_label(p) for p in participants]
    return result
