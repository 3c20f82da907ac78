"""The movement evaluation as a library call: ``affectmotion evaluate --movements``.

:func:`evaluate_movement` trains and validates the movement-type recogniser
(:mod:`~affectmotion.evaluate.movetypes`) and the affect recogniser on a corpus's recordings of
every movement type, generates and scores clips per type and zone and the transitions between
types (:mod:`~affectmotion.evaluate.movement_scoring`,
:mod:`~affectmotion.evaluate.movement_transitions`), next to the shipped default (walking-only)
model's walk scored alike, and writes ``report.json``,
``report.html`` (:mod:`~affectmotion.evaluate.movement_report`) and the affect recogniser
(``recogniser.npz``) into the output folder. The same settings and seed give the same report.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from affectmotion.affect import ZONES
from affectmotion.corpus import load_corpus
from affectmotion.corpus.movement import movement_types
from affectmotion.errors import ConfigError
from affectmotion.evaluate import movement_scoring as MS
from affectmotion.evaluate import movetypes
from affectmotion.evaluate.body import UNIT_SCALES
from affectmotion.evaluate.generation import GibbsPredictor, zone_set
from affectmotion.evaluate.movement_report import write_movement_report
from affectmotion.evaluate.movement_transitions import transition_times
from affectmotion.evaluate.movetypes import MovementRecogniser, clip_movement
from affectmotion.evaluate.protocols import Evaluation, EvaluationSettings, Log
from affectmotion.evaluate.recogniser import AffectRecogniser
from affectmotion.evaluate.report import recogniser_warnings
from affectmotion.evaluate.scoring import Reference, held_out_summary
from affectmotion.evaluate.table import LabelledMotion
from affectmotion.model.checkpoint import Checkpoint, load_checkpoint
from affectmotion.pretrained import default_model_path, resolve_model


def walking_reference(
    recorded: Mapping[str, MS.TypeRecordings],
    movement_rec: MovementRecogniser,
    affect_ref: Reference,
    ms: MS.MovementSettings,
    seed: int,
) -> dict[str, object] | None:
    """The shipped default model's walking, scored as a type's cells are (the same recognisers,
    against the recorded walks): what the issue compares each type's affect recognition with.
    None where the default model has a movement context or the corpus has no walk."""
    path = default_model_path()
    ckpt = load_checkpoint(path)
    if movement_types(ckpt.context) or "walk" not in recorded:
        return None
    zones = [z for z in ZONES if z in set(recorded["walk"].zones)]
    if ms.zones is not None:
        zones = [z for z in zones if z in {x.upper() for x in ms.zones}]
    clips = zone_set(
        ckpt, GibbsPredictor("default walk", ms.gibbs), zones, ms.clips_per_cell,
        round(ms.seconds * ckpt.fps), np.random.default_rng([seed, 99]), False, ms.smoothing,
        ms.feet,
    )  # fmt: skip
    per_zone, rows, bodies = {}, [], []
    for zone in zones:
        cell = [c for c in clips if c.zone == zone]
        entry, affect, ok = MS.score_cell(
            cell, "walk", zone, movement_rec, affect_ref.recogniser, recorded["walk"]
        )
        per_zone[zone] = {"movement": "walk", **entry}
        rows += affect
        bodies += ok
    summary = MS.type_summary(per_zone, rows, bodies, recorded["walk"], affect_ref.n_zones)
    return {"model": str(path), "summary": summary, "per_zone": per_zone}


def score_movements(
    checkpoint: Checkpoint,
    clips: Sequence[LabelledMotion],
    affect_ref: Reference,
    movement_rec: MovementRecogniser,
    ms: MS.MovementSettings,
    seed: int,
    log: Log | None = None,
) -> dict[str, object]:
    """Generate every (type, zone) cell, the transitions and the walking reference, and score
    them (:mod:`~affectmotion.evaluate.movement_scoring`)."""
    types = MS.check_movement_model(checkpoint, "the model")
    recorded = MS.recordings_by_type(clips, movement_rec.offset)
    zones_of = {m: {z for z in r.zones if z} for m, r in recorded.items()}
    cells = MS.plan_cells(types, zones_of, ms)
    by_type: dict[str, dict] = {}
    rows: dict[str, list] = {}
    bodies: dict[str, list] = {}
    for m in dict.fromkeys(m for m, _ in cells):
        zones = [z for t, z in cells if t == m]
        if log is not None:
            log(f"{m}: {ms.clips_per_cell} clips x {len(zones)} zones, {ms.seconds:g} s")
        per_zone = {}
        for zone in zones:
            rng = np.random.default_rng([seed, types.index(m), ZONES.index(zone)])
            gen = MS.cell_clips(checkpoint, m, zone, ms, rng)
            entry, affect, ok = MS.score_cell(
                gen, m, zone, movement_rec, affect_ref.recogniser, recorded[m]
            )
            per_zone[zone] = {"movement": m, **entry}
            rows.setdefault(m, []).extend(affect)
            bodies.setdefault(m, []).extend(ok)
        summary = MS.type_summary(per_zone, rows.get(m, []), bodies.get(m, []), recorded[m],
                                affect_ref.n_zones)  # fmt: skip
        by_type[m] = {"summary": summary, "per_zone": per_zone}
    movement_of = {str(c.name): clip_movement(c) for c in clips}
    scale = UNIT_SCALES[recorded[next(iter(recorded))].bodies[0].units]
    transitions = []
    if ms.transitions > 0:
        asked = set(by_type)
        transitions = transition_times(
            checkpoint, recorded, movement_rec.offset, zones_of, asked, ms, seed, scale, log
        )
    reference = None
    if ms.walking_reference:
        if log is not None:
            log("the default walking model's walk, scored alike (the issue's comparison)")
        reference = walking_reference(recorded, movement_rec, affect_ref, ms, seed)
    return {
        "walking_reference": reference,
        "affect_by_type": MS.held_out_by_type(affect_ref.held, movement_of, affect_ref.n_zones),
        "types": by_type,
        "transitions": transitions,
        "recorded_speed": {
            m: {
                "forward": float(np.mean([x.forward for x in r.roots])) * scale * 100,
                "side": float(np.mean([x.side for x in r.roots])) * scale * 100,
                "speed_min": min(x.speed for x in r.roots) * scale * 100,
                "speed_max": max(x.speed for x in r.roots) * scale * 100,
            }
            for m, r in recorded.items()
        },
    }


def evaluate_movement(
    model: str | Path | None,
    settings: EvaluationSettings,
    movement: MS.MovementSettings | None = None,
    log: Log | None = None,
) -> Evaluation:
    """The movement evaluation of a model with a movement context
    (:mod:`~affectmotion.evaluate.movement_scoring`): the movement-type recogniser trained and
    validated on ``settings.corpus``'s recordings (default: the model's corpus), clips per
    movement type and zone scored, and the transitions; ConfigError for a model without a
    movement context."""
    ms = MS.MovementSettings() if movement is None else movement
    t0 = time.perf_counter()
    path = resolve_model(model)
    ckpt = load_checkpoint(path)
    MS.check_asked(MS.check_movement_model(ckpt, str(path)), ms)
    if ckpt.representation is None:
        raise ConfigError(f"{path}: this checkpoint has no representation to make motion")
    corpus = settings.corpus or ckpt.meta.corpus or "bandai-locomotion"
    clips = load_corpus(
        corpus, settings.data, fps=ckpt.fps, labelled_only=True, progress=settings.progress
    )
    if log is not None:
        log(f"movement recogniser: training and validating on {len(clips)} {corpus} clips")
    windows = movetypes.recorded_windows(clips, movetypes.forward_offset(clips))
    mrec = movetypes.train_movement_recogniser(clips, windows=windows)
    recogniser = {
        **mrec.to_dict(),
        "held_out": movetypes.cross_validate_movements(clips, by="style", windows=windows),
        "held_out_take": movetypes.cross_validate_movements(clips, by="take", windows=windows),
    }
    rec = AffectRecogniser.load(settings.recogniser) if settings.recogniser else None
    ref = MS.affect_reference(clips, np.random.default_rng([settings.seed, 7]), corpus, rec)
    scored = score_movements(ckpt, clips, ref, mrec, ms, settings.seed, log)
    held = held_out_summary(ref.held)
    report = {
        "meta": {
            "title": f"{Path(path).name} on {corpus}, per movement type",
            "mode": "movement",
            "model": str(path),
            "corpus": corpus,
            "seed": settings.seed,
            "clips_per_cell": ms.clips_per_cell,
            "seconds_per_clip": ms.seconds,
            "gibbs": ms.gibbs,
            "transition_streams": ms.transitions,
            "transition_segment_s": ms.segment_s,
            "smoothing": ms.smoothing,
            "feet": ms.feet,
            "seconds": round(time.perf_counter() - t0, 1),
            "command": settings.command,
        },
        "warnings": recogniser_warnings(held["clips"]),
        "movement_recogniser": recogniser,
        "affect_recogniser": {
            "split": "5-fold held-out clips (each clip its own group; zones stratified)",
            "held_out": {**held["clips"], "n_clips": held["n_clips"]},
            "by_type": scored.pop("affect_by_type"),
        },
        **scored,
    }
    out = Path(settings.out)
    json_path, html_path = write_movement_report(out, report)
    ref.recogniser.save(out / "recogniser.npz")
    return Evaluation(report, json_path, html_path)
