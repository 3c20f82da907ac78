"""The movement evaluation's report: ``report.json`` (every figure) and a self-contained
``report.html`` with the recognisers' held-out accuracy, a summary per movement type, a table
per type (a row per zone) and the transitions; and the lines ``affectmotion evaluate
--movements`` prints (:func:`movement_summary_lines`).
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from affectmotion.affect import ZONES
from affectmotion.atomic import atomic_write_text, ensure_dir
from affectmotion.evaluate.report import CSS, format_value, json_safe, lookup

#: the per-zone columns of a type's table: (heading, key)
ZONE_COLUMNS = (
    ("clips", "n_clips"),
    ("diverged", "diverged"),
    ("type recognised", "movement_recognised"),
    ("zone acc", "zone_accuracy"),
    ("valence acc", "valence_level_accuracy"),
    ("arousal acc", "arousal_level_accuracy"),
    ("jerk ratio", "jerk_ratio"),
    ("jerk ratio (own take)", "jerk_ratio_own_take"),
    ("skate ratio", "skating_ratio"),
    ("stalled", "stalled_share"),
)


def _f(v: object, digits: int = 2) -> str:
    return format_value(v, digits)


def _named(counts: Mapping[str, int], own: str) -> str:
    """The other types a type's clips were named as, ``run 2, walk 1``."""
    other = sorted(((n, k) for k, n in counts.items() if k != own), reverse=True)
    return ", ".join(f"{html.escape(k)} {n}" for n, k in other) or "–"


def _recogniser_section(report: Mapping) -> list[str]:
    mr = report.get("movement_recogniser", {})
    parts = [
        "<h2>Movement-type recogniser</h2>",
        "<p>Trained on the recordings only: per window of "
        f"{_f(mr.get('window_s'), 1)} s (hop {_f(mr.get('hop_s'), 2)} s) the root's velocity "
        "where the figure faces and where its hips face, its speed, cadence, stride length and "
        "the shares of frames with no foot down (flight) and both down (double support); "
        "a multinomial logistic regression; a clip is the type of its windows' mean "
        "probabilities. Held out:</p>",
        "<table><tr><th>split</th><th>clips</th><th>clip accuracy</th><th>window accuracy</th>"
        + "".join(f"<th>{html.escape(t)}</th>" for t in mr.get("types", []))
        + "<th>misread</th></tr>",
    ]
    for key in ("held_out", "held_out_take"):
        cv = mr.get(key)
        if not cv:
            continue
        recall = "".join(f"<td>{_f(lookup(cv, 'recall', t))}</td>" for t in mr.get("types", []))
        parts.append(
            f"<tr><td>{html.escape(str(cv['split']))}</td><td>{cv['clips']}</td>"
            f"<td>{_f(cv['accuracy'])}</td><td>{_f(cv['window_accuracy'])}</td>{recall}"
            f"<td class='note'>{html.escape(', '.join(cv.get('wrong', [])))}</td></tr>"
        )
    parts.append("</table>")
    ar = report.get("affect_recogniser", {})
    if ar:
        parts.append(
            "<h2>Affect recogniser (the ceiling per type)</h2><p>The evaluation's affect "
            "recogniser trained on the recordings of every movement type; "
            f"{html.escape(str(ar.get('split', '')))}. Held-out clips per type:</p>"
            "<table><tr><th>type</th><th>clips</th><th>zone acc</th><th>valence acc</th>"
            "<th>arousal acc</th><th>arousal balanced</th></tr>"
        )
        for t, d in [("all", ar.get("held_out", {})), *ar.get("by_type", {}).items()]:
            n = d.get("n_clips", lookup(d, "valence", "n"))
            parts.append(
                f"<tr><td>{html.escape(t)}</td><td>{_f(n, 0)}</td>"
                f"<td>{_f(lookup(d, 'zone', 'accuracy'))}</td>"
                f"<td>{_f(lookup(d, 'valence', 'accuracy'))}</td>"
                f"<td>{_f(lookup(d, 'arousal', 'accuracy'))}</td>"
                f"<td>{_f(lookup(d, 'arousal', 'balanced_accuracy'))}</td></tr>"
            )
        parts.append("</table>")
    return parts


def _type_summary_table(types: Mapping[str, Mapping], reference: Mapping | None) -> str:
    head = (
        "<tr><th>type</th><th>clips</th><th>zones</th><th>type recognised</th>"
        "<th>read as</th><th>zone acc</th><th>valence acc</th><th>arousal acc</th>"
        "<th>arousal balanced</th><th>jerk ratio</th><th>worst zone</th><th>skate ratio</th>"
        "<th>skating (generated / recorded)</th><th>stalled</th><th>diverged</th></tr>"
    )
    rows = []
    named = [(t, t, d) for t, d in types.items()]
    if reference:
        named.append(("walk", "walk: the default walking model", reference))
    for t, label, d in named:
        s = d["summary"]
        a = s.get("affect", {})
        rows.append(
            f"<tr><td>{html.escape(label)}</td><td>{s['n_clips']}</td><td>{s['zones']}</td>"
            f"<td>{_f(s.get('movement_recognised'))}</td>"
            f"<td>{_named(s.get('recognised_as', {}), t)}</td>"
            f"<td>{_f(lookup(a, 'zone', 'accuracy'))}</td>"
            f"<td>{_f(lookup(a, 'valence', 'accuracy'))}</td>"
            f"<td>{_f(lookup(a, 'arousal', 'accuracy'))}</td>"
            f"<td>{_f(lookup(a, 'arousal', 'balanced_accuracy'))}</td>"
            f"<td>{_f(s.get('jerk_ratio'))}</td><td>{_f(s.get('jerk_ratio_max'))}</td>"
            f"<td>{_f(s.get('skating_ratio'))}</td>"
            f"<td>{_f(s.get('skating'), 3)} / {_f(s.get('recorded_skating'), 3)}</td>"
            f"<td>{_f(s.get('stalled_share'))}</td>"
            f"<td>{s.get('diverged', 0)}</td></tr>"
        )
    return f"<table>{head}{''.join(rows)}</table>"


def _zone_table(t: str, per_zone: Mapping[str, Mapping]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c, _ in ZONE_COLUMNS)
    rows = []
    for zone in [z for z in ZONES if z in per_zone]:
        e = per_zone[zone]
        cells = "".join(f"<td>{_f(e.get(k))}</td>" for _, k in ZONE_COLUMNS)
        rows.append(
            f"<tr><td>{zone}</td>{cells}<td>{_named(e.get('recognised_as', {}), t)}</td></tr>"
        )
    return f"<table><tr><th>zone</th>{head}<th>read as</th></tr>{''.join(rows)}</table>"


def _seconds(xs: Sequence[object]) -> str:
    return ", ".join("never" if x is None else f"{x:.2f}" for x in xs)


def _transition_table(transitions: Sequence[Mapping]) -> str:
    rows = []
    for tr in transitions:
        seg = " / ".join(_f(x, 0) for x in tr.get("segments", []))
        rows.append(
            f"<tr><td>{html.escape(str(tr['transition']))}</td><td>{tr['zone']}</td>"
            f"<td>{html.escape(str(tr['measure']))}</td><td>{_f(tr['goal'], 0)}</td>"
            f"<td>{_seconds(tr['reach_s'])}</td><td>{_seconds(tr['back_s'])}</td>"
            f"<td>{seg}</td><td>{_f(tr['lowest_speed'], 0)}</td>"
            "</tr>"
        )
    return (
        "<table><tr><th>transition</th><th>zone</th><th>measure</th><th>goal (cm/s)</th>"
        "<th>reached after (s, per stream)</th><th>half way back after (s)</th>"
        "<th>segment means (cm/s)</th><th>lowest 1-s speed</th></tr>"
        f"{''.join(rows)}</table>"
    )


def render_movement_html(report: Mapping) -> str:
    """The movement report's page."""
    meta = report.get("meta", {})
    title = html.escape(str(meta.get("title", "")))
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>affectmotion movement evaluation: {title}</title><style>{CSS}</style></head>",
        f"<body><h1>Movement evaluation: {title}</h1>",
        "<p class='note'>"
        + " · ".join(
            f"{html.escape(str(k))}: {html.escape(str(v))}"
            for k, v in meta.items()
            if k not in ("title", "command")
        )
        + "</p>",
    ]
    if meta.get("command"):
        parts.append(f"<p class='note'><code>{html.escape(str(meta['command']))}</code></p>")
    for w in report.get("warnings", []):
        parts.append(f"<div class='warn'>{html.escape(w)}</div>")
    parts += _recogniser_section(report)
    types = report.get("types", {})
    parts.append(
        "<h2>Per movement type</h2><p class='note'>Clips generated in each type at each "
        "recorded zone's centre, as <code>generate --movement TYPE</code> writes them. Type "
        "recognised: the share named as their type by the movement recogniser; zone, valence, "
        "arousal acc: the affect recogniser against the commanded zone and levels; jerk and "
        "skate ratio: the clips' mean over the same type's recordings (zones pooled; 'own "
        "take': over that zone's one take of the type); stalled: the share of 1-s windows "
        "under a tenth of the type's recorded joint speed.</p>"
    )
    reference = report.get("walking_reference")
    parts.append(_type_summary_table(types, reference))
    if reference:
        parts.append(
            "<p class='note'>Last row: the shipped default (walking-only) model "
            f"({html.escape(str(reference.get('model', '')))}), the same clips per zone, "
            "scored by the same recognisers against the same recorded walks: the issue's bar "
            "for each type's affect recognition.</p>"
        )
    for t, d in types.items():
        parts.append(f"<h3>{html.escape(t)}</h3>{_zone_table(t, d.get('per_zone', {}))}")
    if reference:
        parts.append(
            "<h3>walk: the default walking model</h3>"
            + _zone_table("walk", reference.get("per_zone", {}))
        )
    if report.get("transitions"):
        parts.append(
            "<h2>Transitions between movement types</h2><p class='note'>Three segments, cut "
            "from one type to the next, through the live agents' switch (the history blended "
            "into a recorded window of the new type). Seconds after the first cut until the "
            "1-s window ending then reaches the goal (speed: the slowest recorded run; side "
            "velocity: half the recorded side steps'), and after the cut back until it is half "
            "way back from the middle segment's mean to the first's; segment means after each "
            "segment's first second (side velocity: + the figure's left).</p>"
        )
        parts.append(_transition_table(report["transitions"]))
    parts.append("</body></html>")
    return "\n".join(parts)


def write_movement_report(out_dir: str | Path, report: Mapping) -> tuple[Path, Path]:
    """Write ``report.json`` and ``report.html`` into ``out_dir`` (atomically)."""
    out = Path(out_dir)
    ensure_dir(out)
    safe = json_safe(report)
    json_path = out / "report.json"
    atomic_write_text(json_path, json.dumps(safe, indent=2, allow_nan=False) + "\n")
    html_path = out / "report.html"
    atomic_write_text(html_path, render_movement_html(safe))
    return json_path, html_path


def movement_summary_lines(report: Mapping) -> list[str]:
    """What a movement run prints: the recogniser's held-out accuracy, per type the share
    recognised as itself and the affect zone accuracy, the slowest transitions, the warnings."""
    cv = lookup(report, "movement_recogniser", "held_out") or {}
    lines = [f"movement recogniser ({cv.get('split', '').split(' (')[0]}): "
             f"clip accuracy {_f(cv.get('accuracy'))}"]  # fmt: skip
    for t, d in report.get("types", {}).items():
        s = d["summary"]
        lines.append(
            f"{t}: recognised as {t} {_f(s.get('movement_recognised'))}, zone "
            f"{_f(lookup(s, 'affect', 'zone', 'accuracy'))}, arousal "
            f"{_f(lookup(s, 'affect', 'arousal', 'accuracy'))}, jerk ratio "
            f"{_f(s.get('jerk_ratio'))}, skate ratio {_f(s.get('skating_ratio'))}, stalled "
            f"{_f(s.get('stalled_share'))}"
        )
    ref = report.get("walking_reference")
    if ref:
        s = ref["summary"]
        lines.append(
            f"default walking model, walk: recognised as walk {_f(s.get('movement_recognised'))}, "
            f"zone {_f(lookup(s, 'affect', 'zone', 'accuracy'))}, arousal "
            f"{_f(lookup(s, 'affect', 'arousal', 'accuracy'))} (the same recognisers)"
        )
    by: dict[str, list] = {}
    for tr in report.get("transitions", []):
        by.setdefault(tr["transition"], []).append(tr)
    for name, trs in by.items():
        fast = [tr["zone"] for tr in trs if tr["reach_max_s"] is not None
                and tr["reach_max_s"] <= 1.0]  # fmt: skip
        never = [tr["zone"] for tr in trs if None in tr["reach_s"]]
        low = min(tr["lowest_speed"] for tr in trs)
        lines.append(
            f"{name}: switched within 1 s in {len(fast)} of {len(trs)} zones (every stream)"
            + (f", never in some stream of {', '.join(never)}" if never else "")
            + f"; lowest 1-s speed {low:.0f} cm/s"
        )
    lines += [f"warning: {w}" for w in report.get("warnings", [])]
    return lines
