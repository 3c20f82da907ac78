"""The report's contents: the scored sets with the recogniser's held-out ceiling and the
warnings (:func:`assemble_report`), the data behind its plots (:func:`set_plot_data`) and the
few lines a run prints (:func:`summary_lines`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from affectmotion.affect import ZONES
from affectmotion.evaluate.report import recogniser_warnings
from affectmotion.evaluate.scoring import Reference, held_out_summary
from affectmotion.evaluate.smoothness import velocity_spectrum
from affectmotion.evaluate.table import ClipFeatures


def assemble_report(
    ref: Reference,
    sets: Sequence[Mapping],
    meta: Mapping,
    transitions: Sequence[Mapping] = (),
) -> dict[str, object]:
    """The report's JSON structure: meta, warnings, recogniser ceiling, scored sets."""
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
            "zones": sorted({z for z in ref.table.zones if z}, key=ZONES.index),
        },
        "sets": list(sets),
        "transitions": list(transitions),
    }


def set_plot_data(ref: Reference, tables: Mapping[str, ClipFeatures]) -> dict[str, dict]:
    """Raw window features, kinematic histograms and velocity spectra per set, for the
    report's plots."""
    feats = {"recorded": {"x": ref.table.x, "zones": ref.table.window_zones}}
    hists, spectra = {}, {}
    for name, bodies in [("recorded", ref.table.bodies)] + [
        (n, t.bodies) for n, t in tables.items()
    ]:
        h = {}
        for key in ("acceleration", "jerk"):
            counts = sum(ref.hist_counts(b, key) for b in bodies)
            h[key] = {"edges": ref.edges[key], "p": counts / max(float(np.sum(counts)), 1.0)}
        hists[name] = h
        sp = velocity_spectrum(bodies)
        if sp is not None:
            spectra[name] = {"freqs": sp[0], "psd": sp[1]}
    for name, t in tables.items():
        feats[name] = {"x": t.x, "zones": t.window_zones}
    return {"features": feats, "histograms": hists, "spectra": spectra}


def summary_lines(report: Mapping) -> list[str]:
    """What a run prints: the recogniser's held-out accuracy, each scored set's affect accuracy,
    Fréchet distance and foot skating, then the warnings."""
    ho = report["recogniser"]["held_out"]
    lines = [
        f"recogniser (held-out recordings): arousal {ho['arousal']['accuracy']:.2f}, "
        f"valence {ho['valence']['accuracy']:.2f}, zone {ho['zone']['accuracy']:.2f}"
    ]
    for s in report["sets"]:
        aff = s.get("affect")
        if aff:
            lines.append(
                f"{s['name']}: zone {aff['zone']['accuracy']:.2f}, valence "
                f"{aff['valence']['accuracy']:.2f}, arousal {aff['arousal']['accuracy']:.2f}, "
                f"FID {s.get('overall', {}).get('fid', float('nan')):.2f}, "
                f"foot skating {s['foot_skating']['ratio']:.3f}"
            )
    lines += [f"warning: {w}" for w in report["warnings"]]
    return lines
