"""Outputs of a study: the ratings CSV, the analysis JSON, a Fig. 7-like figure, a
self-contained HTML report (figure embedded as base64 PNG), and ratings turned into labels.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from affectmotion.apps.study.labels import write_label_csv
from affectmotion.apps.study.manifest import SOURCE_KINDS, StudyManifest
from affectmotion.apps.study.stats import DIMENSIONS, analyze
from affectmotion.apps.study.storage import RatingRecord
from affectmotion.atomic import atomic_write_bytes, atomic_write_text, ensure_dir
from affectmotion.errors import ConfigError

EXPORT_COLUMNS = [
    "participant",
    "clip_id",
    "source_kind",
    "commanded_valence",
    "commanded_arousal",
    "rated_valence",
    "rated_arousal",
    "position",
    "plays",
    "response_ms",
    "created_utc",
    "original_path",
]

KIND_STYLE = {"recorded": ("#1f5fa8", "o"), "generated": ("#c0392b", "s")}


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def ratings_csv(manifest: StudyManifest, ratings: Sequence[RatingRecord]) -> str:
    """All ratings, one row each, joined with the manifest (CSV text)."""
    clips = manifest.by_id()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(EXPORT_COLUMNS)
    for r in ratings:
        clip = clips.get(r.clip_id)
        w.writerow(
            [
                _cell(v)
                for v in (
                    r.participant_label,
                    r.clip_id,
                    clip.source_kind if clip else "",
                    clip.valence if clip else None,
                    clip.arousal if clip else None,
                    r.valence,
                    r.arousal,
                    r.position,
                    r.plays,
                    r.response_ms,
                    r.created_utc,
                    clip.original_path if clip else "",
                )
            ]
        )
    return buf.getvalue()


def write_ratings_csv(
    path: str | Path, manifest: StudyManifest, ratings: Sequence[RatingRecord]
) -> Path:
    atomic_write_text(path, ratings_csv(manifest, ratings))
    return Path(path)


def figure_png(analysis: dict[str, Any]) -> bytes:
    """Mean perceived valence/arousal per commanded level, recorded vs generated, 95% CI."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 4.0), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, dim in zip(axes, DIMENSIONS, strict=True):
        rows = analysis["levels"][dim]
        all_levels = sorted({r["level"] for r in rows})
        span = (max(all_levels) - min(all_levels)) if len(all_levels) > 1 else 1.0
        offset = 0.03 * span
        ax.plot([-1, 1], [-1, 1], ls="--", lw=0.8, color="0.6", label="perceived = commanded")
        for i, kind in enumerate(SOURCE_KINDS):
            mine = [r for r in rows if r["kind"] == kind and r["mean"] is not None]
            if not mine:
                continue
            x = np.array([r["level"] for r in mine]) + (i - 0.5) * 2 * offset
            y = np.array([r["mean"] for r in mine])
            lo = np.array(
                [r["mean"] - (r["ci_low"] if r["ci_low"] is not None else r["mean"]) for r in mine]
            )
            hi = np.array(
                [
                    (r["ci_high"] if r["ci_high"] is not None else r["mean"]) - r["mean"]
                    for r in mine
                ]
            )
            color, marker = KIND_STYLE[kind]
            ax.errorbar(
                x,
                y,
                yerr=[lo, hi],
                fmt=marker + "-",
                color=color,
                capsize=4,
                label=kind,
                lw=1.2,
                ms=5,
            )
        ax.set_xlabel(f"commanded / annotated {dim}")
        ax.set_ylabel(f"perceived {dim} (mean, 95% CI)")
        ax.set_ylim(-1.05, 1.05)
        if all_levels:
            ax.set_xticks(all_levels)
        ax.axhline(0, color="0.85", lw=0.6)
        ax.set_title(dim.capitalize())
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return html.escape(str(value))


def _table(headers: list[str], rows: list[list[Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(v)}</td>" for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_report(analysis: dict[str, Any], png: bytes, title: str = "Perceptual study") -> str:
    """A self-contained HTML page (inline CSS, figure as a data: URI)."""
    img = base64.b64encode(png).decode("ascii")
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title><style>",
        "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:70em;color:#222}",
        "table{border-collapse:collapse;margin:0.6em 0 1.6em}",
        "td,th{border:1px solid #ccc;padding:0.25em 0.6em;text-align:right}",
        "th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}",
        "img{max-width:100%}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f"<p>{analysis['n_participants']} participants "
        f"({analysis['n_complete_participants']} complete), {analysis['n_ratings']} ratings, "
        f"{analysis['n_clips']} clips ("
        + ", ".join(f"{n} {k}" for k, n in analysis["n_clips_by_kind"].items())
        + ").</p>",
        "<h2>Mean perceived affect per commanded level</h2>",
        f"<img alt='mean ratings per level' src='data:image/png;base64,{img}'>",
    ]
    for dim in DIMENSIONS:
        parts.append(f"<h3>{dim.capitalize()}</h3>")
        parts.append(
            _table(
                ["source", "level", "N", "mean", "SD", "95% CI low", "95% CI high"],
                [
                    [r["kind"], r["level"], r["n"], r["mean"], r["sd"], r["ci_low"], r["ci_high"]]
                    for r in analysis["levels"][dim]
                ],
            )
        )
    parts.append("<h2>Mann-Whitney U (recorded vs generated, two-sided)</h2>")
    rows = []
    for dim in DIMENSIONS:
        t = analysis["mann_whitney"][dim]
        rows.append([dim, "all", t["U"], t["p"], t["n1"], t["n2"]])
        for lv in t["per_level"]:
            rows.append([dim, lv["level"], lv["U"], lv["p"], lv["n1"], lv["n2"]])
    parts.append(_table(["dimension", "level", "U", "p", "N1 (recorded)", "N2 (generated)"], rows))
    parts.append("<h2>Cronbach's alpha (raters as items, clips as cases)</h2>")
    rows = []
    for dim in DIMENSIONS:
        for subset, a in analysis["cronbach_alpha"][dim].items():
            rows.append([dim, subset, a["alpha"], a["n_raters"], a["n_clips"]])
    parts.append(_table(["dimension", "clips", "alpha", "raters", "clips (N)"], rows))
    parts.append("<h2>Per clip</h2>")
    parts.append(
        _table(
            [
                "clip",
                "source",
                "commanded V",
                "commanded A",
                "N",
                "mean V",
                "SD V",
                "mean A",
                "SD A",
                "original file",
            ],
            [
                [
                    c["clip_id"],
                    c["source_kind"],
                    c["commanded_valence"],
                    c["commanded_arousal"],
                    c["n"],
                    c["mean_valence"],
                    c["sd_valence"],
                    c["mean_arousal"],
                    c["sd_arousal"],
                    c["original_path"],
                ]
                for c in analysis["clips"]
            ],
        )
    )
    parts.append("</body></html>\n")
    return "".join(parts)


def write_analysis(
    out_dir: str | Path, manifest: StudyManifest, ratings: Sequence[RatingRecord]
) -> dict[str, Path]:
    """Write analysis.json, fig_levels.png, per_clip.csv and report.html into ``out_dir``."""
    out_dir = Path(out_dir)
    ensure_dir(out_dir)
    analysis = analyze(manifest, ratings)
    png = figure_png(analysis)
    paths = {
        "json": out_dir / "analysis.json",
        "figure": out_dir / "fig_levels.png",
        "per_clip": out_dir / "per_clip.csv",
        "html": out_dir / "report.html",
    }
    atomic_write_text(paths["json"], json.dumps(analysis, indent=2) + "\n")
    atomic_write_bytes(paths["figure"], png)
    buf = io.StringIO()
    cols = list(analysis["clips"][0].keys()) if analysis["clips"] else ["clip_id"]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in analysis["clips"]:
        w.writerow([_cell(row[c]) for c in cols])
    atomic_write_text(paths["per_clip"], buf.getvalue())
    atomic_write_text(paths["html"], html_report(analysis, png))
    return paths


def perceived_labels(
    manifest: StudyManifest,
    ratings: Sequence[RatingRecord],
    kinds: Sequence[str] = SOURCE_KINDS,
    min_ratings: int = 1,
) -> list[tuple[str, float, float]]:
    """(original path, mean perceived valence, mean perceived arousal) per rated clip."""
    for k in kinds:
        if k not in SOURCE_KINDS:
            raise ConfigError(f"source kind {k!r} is not one of {', '.join(SOURCE_KINDS)}")
    per: dict[str, list[RatingRecord]] = defaultdict(list)
    for r in ratings:
        per[r.clip_id].append(r)
    rows = []
    for clip in sorted(manifest.clips, key=lambda c: c.original_path):
        rs = per.get(clip.clip_id, [])
        if clip.source_kind not in kinds or len(rs) < max(1, min_ratings):
            continue
        rows.append(
            (
                clip.original_path,
                float(np.mean([r.valence for r in rs])),
                float(np.mean([r.arousal for r in rs])),
            )
        )
    return rows


def write_ratings_as_labels(
    path: str | Path,
    manifest: StudyManifest,
    ratings: Sequence[RatingRecord],
    kinds: Sequence[str] = SOURCE_KINDS,
    min_ratings: int = 1,
) -> tuple[Path, int]:
    """Write the perceived-affect annotation CSV (``path,valence,arousal``); return (path, rows)."""
    rows = perceived_labels(manifest, ratings, kinds, min_ratings)
    if not rows:
        raise ConfigError(
            f"no clip of kind {', '.join(kinds)} has at least {max(1, min_ratings)} rating(s)"
        )
    return write_label_csv(path, rows), len(rows)
