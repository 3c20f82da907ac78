"""The evaluation report: ``report.json`` (every figure) and a self-contained ``report.html``.

The HTML file has no external references: styles are inline and the plots (matplotlib, Agg) are
embedded as base64 PNG images, so it can be mailed or archived as one file. Plots: the per-zone
confusion matrix of each scored set, a figure like the paper's Fig. 7 (mean recognised valence
and arousal per commanded level, recorded vs generated, 95% CI), transition trajectories against
their schedules, feature distributions per zone, and the acceleration/jerk histograms.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from affectmotion.affect import ZONES
from affectmotion.atomic import atomic_write_text, ensure_dir
from affectmotion.evaluate.features import FEATURES

LEVEL_LABELS = ("low", "neutral", "high")
KEY_FEATURES = (
    "speed", "cadence", "stride_length", "head_inclination", "trunk_flexion", "arm_swing",
    "jerk_mean", "effort_weight", "qom", "expansion_volume",
)  # fmt: skip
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
                f"accuracy {bal:.2f}, Spearman {_fmt(rho, 2)}"
            )
            if weak_levels:
                text += "; recognised: " + ", ".join(weak_levels)
            out.append(
                text + f"): {dim} figures of generated clips mean little beyond that ceiling."
            )
    return out


# -- plots -------------------------------------------------------------------------------------
def _png(fig: object) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_confusions(sets: Sequence[Mapping]) -> str | None:
    """Commanded zone (rows) x recognised zone (columns), one panel per set."""
    sets = [s for s in sets if s.get("zone_confusion")]
    if not sets:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(sets), figsize=(4.2 * len(sets), 4.0), squeeze=False)
    for ax, s in zip(axes[0], sets, strict=True):
        cm = np.asarray(s["zone_confusion"], dtype=float)
        rows = cm.sum(axis=1, keepdims=True)
        frac = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
        ax.imshow(frac, vmin=0, vmax=1, cmap="Blues")
        for i in range(len(ZONES)):
            for j in range(len(ZONES)):
                if cm[i, j]:
                    ax.text(j, i, int(cm[i, j]), ha="center", va="center", fontsize=7,
                            color="white" if frac[i, j] > 0.5 else "black")  # fmt: skip
        ax.set_xticks(range(len(ZONES)), ZONES, rotation=90, fontsize=7)
        ax.set_yticks(range(len(ZONES)), ZONES, fontsize=7)
        ax.set_xlabel("recognised zone")
        ax.set_ylabel("commanded zone")
        ax.set_title(str(s["name"]), fontsize=9)
    return _png(fig)


def plot_fig7(sets: Sequence[Mapping]) -> str | None:
    """Mean recognised valence / arousal per commanded level with 95% CI, one line per set."""
    sets = [s for s in sets if s.get("fig7")]
    if not sets:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    width = 0.8 / max(1, len(sets))
    for k, s in enumerate(sets):
        for ax, dim in zip(axes, ("valence", "arousal"), strict=True):
            rows = s["fig7"][dim]
            x = np.arange(3) + (k - (len(sets) - 1) / 2) * width
            m = np.array([np.nan if r["mean"] is None else r["mean"] for r in rows], float)
            lo = np.array([np.nan if r["lo"] is None else r["lo"] for r in rows], float)
            hi = np.array([np.nan if r["hi"] is None else r["hi"] for r in rows], float)
            ax.errorbar(x, m, yerr=[m - lo, hi - m], fmt="o-", capsize=3, label=str(s["name"]))
    for ax, dim in zip(axes, ("valence", "arousal"), strict=True):
        ax.plot([0, 2], [-1, 1], ":", color="grey", lw=1, label="ideal")
        ax.set_xticks(range(3), LEVEL_LABELS)
        ax.set_xlabel(f"commanded {dim}")
        ax.set_ylabel(f"recognised {dim}")
        ax.axhline(0, color="lightgrey", lw=0.8)
    axes[1].legend(fontsize=7, loc="upper left")
    return _png(fig)


def plot_transitions(transitions: Sequence[Mapping]) -> str | None:
    """Recognised valence and arousal over time against each commanded schedule."""
    if not transitions:
        return None
    plt = _plt()
    fig, axes = plt.subplots(
        len(transitions), 2, figsize=(9, 2.4 * len(transitions)), squeeze=False
    )
    for row, tr in zip(axes, transitions, strict=True):
        t = np.asarray(tr["times"], float)
        for d, (ax, dim) in enumerate(zip(row, ("valence", "arousal"), strict=True)):
            mean = np.asarray(tr["recognised_mean"], float)[:, d]
            lo = np.asarray(tr["recognised_lo"], float)[:, d]
            hi = np.asarray(tr["recognised_hi"], float)[:, d]
            ax.fill_between(t, lo, hi, alpha=0.25)
            ax.plot(t, mean, label="recognised (mean, 95% CI)")
            ax.plot(t, np.asarray(tr["commanded"], float)[:, d], "k--", label="commanded")
            top = float(np.nanmax(np.abs(np.r_[mean, 1.0])))
            ax.set_ylim(-min(max(1.6, 1.1 * top), 3.0), min(max(1.6, 1.1 * top), 3.0))
            ax.set_title(f"{tr['name']}: {dim}", fontsize=9)
            ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def plot_features(
    features: Mapping[str, Mapping], names: Sequence[str] = KEY_FEATURES
) -> str | None:
    """Box plots of key window features per zone, one box per set (recorded first); the value
    axis is limited to the recordings' range (+- its width) so one runaway set cannot flatten
    the others."""
    if not features:
        return None
    plt = _plt()
    idx = {n: i for i, n in enumerate(FEATURES)}
    names = [n for n in names if n in idx]
    sets = list(features)
    zones = [z for z in ZONES if any(z in set(features[s]["zones"]) for s in sets)]
    if not zones:
        return None
    cols = 2
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.3 * rows), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    width = 0.8 / len(sets)
    for ax, name in zip(axes.ravel(), names, strict=False):
        for k, s in enumerate(sets):
            x = np.asarray(features[s]["x"], float)
            zs = np.asarray(features[s]["zones"], dtype=object)
            data, pos = [], []
            for i, z in enumerate(zones):
                v = x[zs == z, idx[name]] if len(x) else np.zeros(0)
                if len(v):
                    data.append(v)
                    pos.append(i + (k - (len(sets) - 1) / 2) * width)
            if data:
                bp = ax.boxplot(data, positions=pos, widths=width * 0.9, showfliers=False,
                                patch_artist=True)  # fmt: skip
                for patch in bp["boxes"]:
                    patch.set_facecolor(colors[k % len(colors)])
                    patch.set_alpha(0.6)
        ax.set_xticks(range(len(zones)), zones, fontsize=7)
        ax.set_title(f"{name}: {FEATURES[name]}", fontsize=8)
        rec = np.asarray(features[sets[0]]["x"], float)
        if len(rec):  # keep the recordings readable when a generated set runs wild
            lo, hi = np.percentile(rec[:, idx[name]], [1, 99])
            span = max(hi - lo, 1e-9)
            cur = ax.get_ylim()
            ax.set_ylim(max(cur[0], lo - span), min(cur[1], hi + span))
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colors[k % len(colors)], alpha=0.6)
               for k in range(len(sets))]  # fmt: skip
    fig.legend(handles, sets, loc="upper center", ncol=len(sets), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return _png(fig)


def plot_histograms(histograms: Mapping[str, Mapping]) -> str | None:
    """Acceleration and jerk magnitude histograms (recorded vs each set)."""
    if not histograms:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for ax, key in zip(axes, ("acceleration", "jerk"), strict=True):
        for name, h in histograms.items():
            if key not in h:
                continue
            edges = np.asarray(h[key]["edges"], float)
            p = np.asarray(h[key]["p"], float)
            centres = (edges[:-1] + np.minimum(edges[1:], edges[-2] * 1.02)) / 2
            ax.plot(centres, p, label=name)
        ax.set_xlabel(f"{key} magnitude (m/s^{2 if key == 'acceleration' else 3})")
        ax.set_ylabel("fraction")
        ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    return _png(fig)


# -- HTML --------------------------------------------------------------------------------------
_CSS = """
body{font-family:system-ui,sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:13px}
td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
.warn{background:#fff4d6;border-left:4px solid #e0a800;padding:.5em 1em;margin:.5em 0}
.note{color:#555;font-size:13px}img{max-width:100%}h2{margin-top:1.6em}
"""


def _fmt(v: object, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        if abs(v) >= 1e5:
            return f"{v:.2e}"
        return f"{v:.{digits}f}"
    return html.escape(str(v))


def _get(d: Mapping, *path: str) -> object:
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
    ("valid", ("valid_fraction",)),
    ("diversity", ("diversity",)),
    ("multimodality", ("multimodality",)),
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
    ("MW p valence", ("mann_whitney", "valence", "p")),
    ("MW p arousal", ("mann_whitney", "arousal", "p")),
)


def _summary_table(sets: Sequence[Mapping]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c, _ in SUMMARY_COLUMNS)
    rows = []
    for s in sets:
        cells = "".join(f"<td>{_fmt(_get(s, *path))}</td>" for _, path in SUMMARY_COLUMNS)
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
            v = _get(e, *path)
            if c == "valence" and isinstance(v, list):
                cells.append(f"<td>{_fmt(v[0], 2)}, {_fmt(v[1], 2)}</td>")
            else:
                cells.append(f"<td>{_fmt(v)}</td>")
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
                f"<td>{_fmt(r.get('commanded'), 2)}</td><td>{_fmt(r.get('initial'), 2)}</td>"
                f"<td>{_fmt(r.get('final'), 2)}</td><td>{_fmt(r.get('lag'), 2)}</td>"
                f"<td>{_fmt(r.get('settling'), 2)}</td><td>{_fmt(r.get('overshoot'), 2)}</td></tr>"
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
        f"<style>{_CSS}</style></head><body>",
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
            rec_cells = "".join(f"<td>{_fmt(_get(d, 'recall', lev))}</td>" for lev in LEVEL_LABELS)
            parts.append(
                f"<tr><td>{dim}</td><td>{_fmt(d.get('accuracy'))}</td>"
                f"<td>{_fmt(d.get('balanced_accuracy'))}</td><td>{_fmt(d.get('chance'))}</td>"
                f"<td>{_fmt(d.get('spearman'))}</td><td>{_fmt(d.get('mae'))}</td>{rec_cells}</tr>"
            )
        parts.append(
            f"<tr><td>zone</td><td>{_fmt(_get(ho, 'zone', 'accuracy'))}</td><td></td>"
            f"<td>{_fmt(_get(ho, 'zone', 'chance'))}</td><td></td><td></td><td></td><td></td>"
            "<td></td></tr></table>"
        )
    parts.append("<h2>Summary</h2>")
    parts.append(
        "<p class='note'>Each set against the recordings of the same zones. 'recorded "
        "(held-out)' is the ideal: affect from held-out predictions, quality as one half of "
        "each zone's takes against the other half. Lower is better for FID, KID, NPSS, "
        "Hellinger distances (H) and foot skating.</p>"
    )
    parts.append(_summary_table(sets))
    for key, title in (
        ("fig7", "Recognised affect per commanded level (cf. the paper's Fig. 7)"),
        ("confusion", "Per-zone confusion"),
        ("transitions", "Transitions"),
        ("features", "Feature distributions per zone"),
        ("histograms", "Acceleration and jerk histograms"),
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
    }
    html_path = out / "report.html"
    atomic_write_text(html_path, render_html(safe, plots))
    return json_path, html_path
