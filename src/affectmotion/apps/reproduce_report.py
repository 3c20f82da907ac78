"""The Markdown report of ``affectmotion reproduce paper``: each figure of Section V next to the
paper's claim (from the report dictionary :func:`affectmotion.apps.reproduce.reproduce_paper`
writes to ``report.json``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def _fmt(x: Sequence[float] | float | None) -> str:
    if x is None:
        return "-"
    if isinstance(x, int | float):
        return f"{x:+.2f}"
    return "(" + ", ".join(f"{v:+.2f}" for v in x) + ")"


def report_markdown(r: dict[str, Any]) -> str:
    """``report.md``: the report ``r`` as Markdown tables, one section per experiment."""
    lines = [
        "# Section V of Alemi, Li & Pasquier (2015), reproduced",
        "",
        f"Model: `{r['model']}`, seed {r['seed']}. Recognised values come from an affect "
        "recogniser trained on the recorded bandai-walk clips only (valence, arousal in [-1, 1]).",
        "",
        "## V.A Expressivity",
        f"Paper: {r['paper']['V.A']}.",
        "",
        "| zone | commanded | recognised (generated) | speed generated | speed recorded |",
        "| --- | --- | --- | --- | --- |",
    ]
    for z in r["V.A"]:
        lines.append(
            f"| {z['zone']} | {_fmt(z['commanded'])} | {_fmt(z['recognised_generated'])} | "
            f"{z['walking_speed_generated']} | {z['walking_speed_recorded'] or '-'} |"
        )
    base = r.get("V.A_baselines") or {}
    if base:
        names = list(base)
        lines += [
            "",
            "The same zones from the baselines (made as `generate` writes clips): recognised "
            "(valence, arousal) and walking speed.",
            "",
            "| zone | generated | " + " | ".join(names) + " |",
            "| --- | --- | " + " | ".join("---" for _ in names) + " |",
        ]
        for k, z in enumerate(r["V.A"]):
            cells = [
                f"{_fmt(base[n][k]['recognised'])} {base[n][k]['walking_speed']}" for n in names
            ]
            lines.append(
                f"| {z['zone']} | {_fmt(z['recognised_generated'])} "
                f"{z['walking_speed_generated']} | " + " | ".join(cells) + " |"
            )
    lines += [
        "",
        "![zones](V.A_zones.png)",
        "",
        "## V.B Transitions",
        f"Paper: {r['paper']['V.B']}.",
        "",
        f"Model: `{r.get('transition_model', r['model'])}`.",
        "",
    ]
    lines += [
        "| transition | recognised before | after | right direction | speed before -> after "
        "| stillest second after (of the mean before) |"
    ]
    lines += ["| --- | --- | --- | --- | --- | --- |"]
    for t in r["V.B"]:
        lines.append(
            f"| {t['transition']} | {_fmt(t['recognised_before'])} | {_fmt(t['recognised_after'])} "
            f"| {'yes' if t['moves_the_right_way'] else 'no'} | {t['speed_before']} -> "
            f"{t['speed_after']} | {t['stillest_after']:.2f} |"
        )
    c = r["V.C"]
    lines += ["", "## V.C Extrapolation", f"Paper: {r['paper']['V.C']}.", ""]
    lines += ["| commanded arousal | recognised (v, a) | walking speed |", "| --- | --- | --- |"]
    for p in c["points"]:
        lines.append(
            f"| {p['commanded_arousal']:+.1f} | {_fmt(p['recognised'])} | {p['walking_speed']} |"
        )
    lines += [
        "",
        "Speed rises monotonically with arousal: "
        f"{'yes' if c['speed_monotonic_in_arousal'] else 'no'}; beyond +-1 it exaggerates: "
        f"{'yes' if c['exaggerates_beyond_recorded'] else 'no'}.",
        "",
        "## V.D Validation",
        f"Paper: {r['paper']['V.D']}.",
        "",
        f"Automatic raters: {r['V.D']['n_raters']} {r['V.D']['raters']}.",
        "",
        "| dimension | Mann-Whitney U | p | N1, N2 | Cronbach's alpha |",
        "| --- | --- | --- | --- | --- |",
    ]
    for dim in ("valence", "arousal"):
        d = r["V.D"][dim]
        mw = d["mann_whitney"]
        alpha = d["cronbach_alpha"]
        lines.append(
            f"| {dim} | {mw['U']} | {mw['p']:.3f} | {mw['n1']}, {mw['n2']} | "
            f"{'-' if alpha is None else f'{alpha:.2f}'} |"
        )
    lines += ["", "Mean rating per commanded level (95% CI):", ""]
    for dim in ("valence", "arousal"):
        for key, m in r["V.D"][dim]["levels"].items():
            ci = "" if m["ci_low"] is None else f" [{m['ci_low']:+.2f}, {m['ci_high']:+.2f}]"
            lines.append(f"- {dim}, {key}: {m['mean']:+.2f}{ci} (n={m['n']})")
    if "study_dir" in r["V.D"]:
        lines += [
            "",
            f"The study kit is prepared in `{r['V.D']['study_dir']}` "
            f"({r['V.D']['study_clips']} clips): `affectmotion study serve` runs it with people.",
        ]
    return "\n".join(lines) + "\n"
