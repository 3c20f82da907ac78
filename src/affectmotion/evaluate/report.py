"""The evaluation report: ``report.json`` (every figure) and a self-contained ``report.html``.

The HTML file has no external references: styles are inline and the plots (matplotlib, Agg) are
embedded as base64 PNG images (drawn by :mod:`~affectmotion.evaluate.plots`), so it can be
mailed or archived as one file. Tables: every set's summary (affect, distances, the motion-quality
ratios of :mod:`~affectmotion.evaluate.smoothness`) and its figures per zone.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from affectmotion.affect import ZONES
from affectmotion.atomic import atomic_write_text, ensure_dir
from affectmotion.evaluate.plots import (
    LEVEL_LABELS,
    plot_confusions,
    plot_features,
    plot_fig7,
    plot_histograms,
    plot_spectra,
    plot_transitions,
)

WEAK_BALANCED = 0.7
WEAK_SPEARMAN = 0.6


def json_safe(obj: object) -> object:
    """Nested data with NaN/inf as None and numpy scalars/arrays as plain Python."""
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def recogniser_warnings(held_out: Mapping) -> list[str]:
    """Plain-language warnings where the recogniser is weak on held-out recordings: a balanced
    accuracy under 0.7, a Spearman correlation under 0.6, or a level recognised in fewer than
    half of its held-out clips."""
    out = []
    for dim in ("valence", "arousal"):
        d = held_out.get(dim, {})
        bal, rho, cm = d.get("balanced_accuracy"), d.get("spearman"), d.get("confusion")
        if bal is None:
            continue
        weak_levels = []
        if cm:
            for lev, row in zip(LEVEL_LABELS, cm, strict=True):
                n = sum(row)
                right = row[LEVEL_LABELS.index(lev)]
                if n and right / n < 0.5:
                    weak_levels.append(f"{lev} {dim} in {right} of {n} held-out clips")
        if bal < WEAK_BALANCED or rho is None or rho < WEAK_SPEARMAN or weak_levels:
            text = (
                f"{dim.capitalize()} is weakly recognised on held-out recordings (balanced "
                f"accuracy {bal:.2f}, Spearman {format_value(rho, 2)}"
            )
            if weak_levels:
                text += "; recognised: " + ", ".join(weak_levels)
            out.append(
                text + f"): {dim} figures of generated clips mean little beyond that ceiling."
            )
    return out


# -- HTML --------------------------------------------------------------------------------------
CSS = """
body{font-family:system-ui,sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:13px}
td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
.warn{background:#fff4d6;border-left:4px solid #e0a800;padding:.5em 1em;margin:.5em 0}
.note{color:#555;font-size:13px}img{max-width:100%}h2{margin-top:1.6em}
"""


def format_value(v: object, digits: int = 3) -> str:
    """A table cell: a float to ``digits`` places, '–' for a missing or non-finite value."""
    if v is None:
        return "–"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        if abs(v) >= 1e5:
            return f"{v:.2e}"
        return f"{v:.{digits}f}"
    return html.escape(str(v))


#: the page style and the cell format the movement report shares (evaluate/movement_report.py)
def lookup(d: object, *path: str) -> object:
    """``d[path[0]][path[1]]...`` of nested mappings, None where a key is missing."""
    for p in path:
        if not isinstance(d, Mapping) or p not in d:
            return None
        d = d[p]
    return d


SUMMARY_COLUMNS = (
    ("zone acc", ("affect", "zone", "accuracy")),
    ("valence acc", ("affect", "valence", "accuracy")),
    ("arousal acc", ("affect", "arousal", "accuracy")),
    ("valence rho", ("affect", "valence", "spearman")),
    ("arousal rho", ("affect", "arousal", "spearman")),
    ("valence MAE", ("affect", "valence", "mae")),
    ("arousal MAE", ("affect", "arousal", "mae")),
    ("FID", ("overall", "fid")),
    ("KID", ("overall", "kid")),
    ("NPSS", ("overall", "npss")),
    ("H(acc)", ("overall", "hellinger_acceleration")),
    ("H(jerk)", ("overall", "hellinger_jerk")),
    ("foot skate", ("foot_skating", "ratio")),
    ("jerk ratio", ("motion_quality", "jerk_ratio")),
    ("worst jerk ratio", ("motion_quality", "jerk_ratio_max")),
    ("skate ratio", ("motion_quality", "skating_ratio")),
    ("stalled", ("motion_quality", "stalled_share")),
    ("valid", ("valid_fraction",)),
    ("diversity", ("diversity",)),
    ("multimodality", ("multimodality",)),
    ("seed variety", ("seed_variety",)),
)
ZONE_COLUMNS = (
    ("clips", ("n_clips",)),
    ("diverged", ("diverged",)),
    ("zone acc", ("zone_accuracy",)),
    ("valence", ("recognised_mean",)),
    ("FID", ("fid",)),
    ("KID", ("kid",)),
    ("NPSS", ("npss",)),
    ("H(jerk)", ("hellinger_jerk",)),
    ("foot skate", ("foot_skating",)),
    ("jerk ratio", ("jerk_ratio",)),
    ("skate ratio", ("skating_ratio",)),
    ("stalled", ("stalled_share",)),
    ("MW p valence", ("mann_whitney", "valence", "p")),
    ("MW p arousal", ("mann_whitney", "arousal", "p")),
)


def _summary_table(sets: Sequence[Mapping]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c, _ in SUMMARY_COLUMNS)
    rows = []
    for s in sets:
        cells = "".join(f"<td>{format_value(lookup(s, *path))}</td>" for _, path in SUMMARY_COLUMNS)
        rows.append(f"<tr><td>{html.escape(str(s['name']))}</td>{cells}</tr>")
    return f"<table><tr><th>set</th>{head}</tr>{''.join(rows)}</table>"


def _zone_table(s: Mapping) -> str:
    per = s.get("per_zone") or {}
    if not per:
        return ""
    head = "".join(
        f"<th>{html.escape(c if c != 'valence' else 'recognised v, a')}</th>"
        for c, _ in ZONE_COLUMNS
    )
    rows = []
    for zone in [z for z in ZONES if z in per]:
        e = per[zone]
        cells = []
        for c, path in ZONE_COLUMNS:
            v = lookup(e, *path)
            if c == "valence" and isinstance(v, list):
                cells.append(f"<td>{format_value(v[0], 2)}, {format_value(v[1], 2)}</td>")
            else:
                cells.append(f"<td>{format_value(v)}</td>")
        rows.append(f"<tr><td>{zone}</td>{''.join(cells)}</tr>")
    return f"<table><tr><th>zone</th>{head}</tr>{''.join(rows)}</table>"


def _transition_table(transitions: Sequence[Mapping]) -> str:
    if not transitions:
        return ""
    rows = []
    for tr in transitions:
        for dim, r in (tr.get("response") or {}).items():
            rows.append(
                f"<tr><td>{html.escape(str(tr['name']))}</td><td>{dim}</td>"
                + "".join(
                    f"<td>{format_value(r.get(k), 2)}</td>"
                    for k in ("commanded", "initial", "final", "lag", "settling", "overshoot")
                )
                + "</tr>"
            )
    return (
        "<table><tr><th>transition</th><th>dimension</th><th>commanded step</th>"
        "<th>recognised before</th><th>after</th><th>lag (s)</th><th>settling (s)</th>"
        f"<th>overshoot</th></tr>{''.join(rows)}</table>"
    )


def render_html(report: Mapping, plots: Mapping[str, str | None]) -> str:
    """The report page; ``plots`` maps a plot name to base64 PNG data (or None)."""
    meta = report.get("meta", {})
    sets = list(report.get("sets", []))
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>affectmotion evaluation: {html.escape(str(meta.get('title', '')))}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>Evaluation: {html.escape(str(meta.get('title', '')))}</h1>",
        "<p class='note'>" + " · ".join(
            f"{html.escape(str(k))}: {html.escape(str(v))}"
            for k, v in meta.items() if k not in ("title", "command")
        ) + "</p>",
    ]  # fmt: skip
    if meta.get("command"):
        parts.append(f"<p class='note'><code>{html.escape(str(meta['command']))}</code></p>")
    for w in report.get("warnings", []):
        parts.append(f"<div class='warn'>{html.escape(w)}</div>")
    rec = report.get("recogniser", {})
    if rec:
        ho = rec.get("held_out", {})
        parts.append("<h2>Affect recogniser (the ceiling)</h2>")
        parts.append(
            "<p>Trained on recorded clips only; scored on held-out takes (grouped "
            "cross-validation, no take on both sides). Generated clips cannot be expected to be "
            "recognised better than this.</p><table><tr><th>dimension</th><th>accuracy</th>"
            "<th>balanced</th><th>chance</th><th>Spearman</th><th>MAE</th>"
            "<th>recall low</th><th>neutral</th><th>high</th></tr>"
        )
        for dim in ("valence", "arousal"):
            d = ho.get(dim, {})
            rec_cells = "".join(
                f"<td>{format_value(lookup(d, 'recall', lev))}</td>" for lev in LEVEL_LABELS
            )
            parts.append(
                f"<tr><td>{dim}</td><td>{format_value(d.get('accuracy'))}</td>"
                f"<td>{format_value(d.get('balanced_accuracy'))}</td><td>{format_value(d.get('chance'))}</td>"
                f"<td>{format_value(d.get('spearman'))}</td><td>{format_value(d.get('mae'))}</td>{rec_cells}</tr>"
            )
        parts.append(
            f"<tr><td>zone</td><td>{format_value(lookup(ho, 'zone', 'accuracy'))}</td><td></td>"
            f"<td>{format_value(lookup(ho, 'zone', 'chance'))}</td>"
            "<td></td><td></td><td></td><td></td><td></td></tr></table>"
        )
    parts.append("<h2>Summary</h2>")
    parts.append(
        "<p class='note'>Each set against the recordings of the same zones. 'recorded "
        "(held-out)' is the ideal: affect from held-out predictions, quality as one half of "
        "each zone's takes against the other half. Lower is better for FID, KID, NPSS, "
        "Hellinger distances (H) and foot skating. Jerk ratio, skate ratio: the set's mean "
        "over the recordings' of the same zone (1 is the recordings' own level; 'worst' is the "
        "highest zone); stalled: the share of 1-s windows whose root-relative joint speed is "
        "under a tenth of the zone's recorded speed; seed variety: the feature distance "
        "between two clips that continue the same seed window (0: the same clip every "
        "time).</p>"
    )
    parts.append(_summary_table(sets))
    for key, title in (
        ("fig7", "Recognised affect per commanded level (cf. the paper's Fig. 7)"),
        ("confusion", "Per-zone confusion"),
        ("transitions", "Transitions"),
        ("features", "Feature distributions per zone"),
        ("histograms", "Acceleration and jerk histograms"),
        ("spectra", "Velocity spectra (jitter is the power above the gait's few Hz)"),
    ):
        if key == "transitions" and report.get("transitions"):
            parts.append(f"<h2>{title}</h2>")
            parts.append(_transition_table(report["transitions"]))
            if plots.get(key):
                parts.append(f"<img alt='{key}' src='data:image/png;base64,{plots[key]}'>")
            continue
        if plots.get(key):
            parts.append(f"<h2>{title}</h2>")
            parts.append(f"<img alt='{key}' src='data:image/png;base64,{plots[key]}'>")
    for s in sets:
        table = _zone_table(s)
        if table:
            parts.append(f"<h2>Per zone: {html.escape(str(s['name']))}</h2>{table}")
            if s.get("too_short"):
                parts.append(
                    "<p class='note'>Too short for a feature window: "
                    + html.escape(", ".join(s["too_short"]))
                    + "</p>"
                )
    parts.append(
        "<p class='note'>Mann-Whitney U (MW): recognised ratings of recorded vs scored clips of "
        "the same zone, two-sided; a large p means no detectable difference (the paper's test). "
        "FID on few windows is biased upwards; KID is unbiased for small sets.</p>"
    )
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(
    out_dir: str | Path, report: Mapping, plot_data: Mapping | None = None
) -> tuple[Path, Path]:
    """Write ``report.json`` and ``report.html`` into ``out_dir`` (atomically)."""
    out = Path(out_dir)
    ensure_dir(out)
    safe = json_safe(report)
    json_path = out / "report.json"
    atomic_write_text(json_path, json.dumps(safe, indent=2, allow_nan=False) + "\n")
    plot_data = plot_data or {}
    sets = list(safe.get("sets", []))
    plots = {
        "fig7": plot_fig7(sets),
        "confusion": plot_confusions(sets),
        "transitions": plot_transitions(safe.get("transitions", [])),
        "features": plot_features(plot_data.get("features", {})),
        "histograms": plot_histograms(plot_data.get("histograms", {})),
        "spectra": plot_spectra(plot_data.get("spectra", {})),
    }
    html_path = out / "report.html"
    atomic_write_text(html_path, render_html(safe, plots))
    return json_path, html_path
