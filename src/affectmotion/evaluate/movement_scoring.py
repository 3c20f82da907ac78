"""The movement evaluation of a model with a movement context (issue 22): clips generated per
movement type and recorded zone, scored per type and zone, and the transitions between types.

Every cell (type x zone) gets ``clips_per_cell`` clips made as ``affectmotion generate --movement
TYPE`` writes them (the sampler's defaults, rows smoothed, feet planted), each with its own
generator drawn from ``[seed, type, zone]`` (a run on a subset of types or zones gives the same
clips for the cells it has). Scored per cell:

- **movement recognition**: the share of clips the movement-type recogniser
  (:mod:`~affectmotion.evaluate.movetypes`, trained on the recordings only) names as the
  commanded type;
- **affect recognition**: the affect recogniser's (trained on the corpus's recordings of every
  type) zone and level accuracies against the commanded zone;
- **jerk, skating ratio, stalled share** (:mod:`~affectmotion.evaluate.smoothness`, the foot
  skating of :mod:`~affectmotion.evaluate.metrics`): the cell's clips against the recordings of
  the same type, zones pooled (one take per type and zone is too little to compare with alone).

The transitions between types: :mod:`~affectmotion.evaluate.movement_transitions`; the whole
run: :mod:`~affectmotion.evaluate.movement_protocol`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from affectmotion.affect import ZONES, levels_of, zone_centre, zone_code
from affectmotion.corpus.clip import Clip
from affectmotion.corpus.movement import movement_context, movement_types
from affectmotion.errors import ConfigError
from affectmotion.evaluate import metrics as M
from affectmotion.evaluate import smoothness as S
from affectmotion.evaluate.body import Body, to_body
from affectmotion.evaluate.generation import GeneratedClip, GibbsPredictor
from affectmotion.evaluate.movement import RootMotion, root_motion
from affectmotion.evaluate.movetypes import MovementRecogniser, clip_movement, movement_windows
from affectmotion.evaluate.recogniser import AffectRecogniser, HeldOut
from affectmotion.evaluate.scoring import Reference, affect_scores, build_reference
from affectmotion.evaluate.table import LabelledMotion, featurise
from affectmotion.generate.export import reference_bone_lengths, rows_to_motion
from affectmotion.generate.feet import clean_motions, foot_reference
from affectmotion.generate.smoothing import smooth_rows
from affectmotion.model.checkpoint import Checkpoint

Log = Callable[[str], None]


@dataclass(frozen=True)
class MovementSettings:
    """What the movement evaluation generates: ``clips_per_cell`` clips of ``seconds`` per
    movement type and zone (``types``/``zones``: None for all the model's types and each type's
    recorded zones), ``gibbs`` steps per frame, ``transitions`` streams per transition and zone
    (0: none) of three ``segment_s`` segments, rows smoothed (``smoothing``) and, with ``feet``,
    feet planted, as ``generate`` writes them; with ``walking_reference``, the shipped default
    (walking-only) model's clips in the walk's recorded zones scored the same way
    (:func:`walking_reference`)."""

    clips_per_cell: int = 8
    seconds: float = 8.0
    gibbs: int = 30
    transitions: int = 4
    segment_s: float = 4.0
    types: tuple[str, ...] | None = None
    zones: tuple[str, ...] | None = None
    smoothing: str = "zero-phase"
    feet: bool = True
    walking_reference: bool = True


def check_movement_model(checkpoint: Checkpoint, where: str) -> tuple[str, ...]:
    """The model's movement types; ConfigError (one line) for a model without any."""
    types = movement_types(checkpoint.context)
    if not types:
        raise ConfigError(
            f"{where}: this model has no movement context (its context: "
            f"{', '.join(checkpoint.context.names)}); the movement evaluation needs one "
            "(e.g. --model bandai-locomotion)"
        )
    return types


def check_asked(types: Sequence[str], ms: MovementSettings) -> None:
    """ConfigError (one line) for an asked movement type the model lacks or an unknown zone."""
    for m in ms.types or ():
        if m not in types:
            raise ConfigError(
                f"--movements: unknown movement {m!r}; choose from {', '.join(types)}"
            )
    for z in ms.zones or ():
        if z.upper() not in ZONES:
            raise ConfigError(f"zone {z!r}: use one of {', '.join(ZONES)}")


def plan_cells(
    types: Sequence[str], recorded: Mapping[str, Mapping[str, list]], ms: MovementSettings
) -> list[tuple[str, str]]:
    """The (type, zone) cells to generate: the asked types' recorded zones (or the asked ones;
    ``recorded``: the zones each type was recorded in)."""
    check_asked(types, ms)
    asked = tuple(types) if ms.types is None else tuple(ms.types)
    for m in asked:
        if m not in recorded:
            raise ConfigError(f"--movements: the corpus has no recording of movement {m!r}")
    cells = []
    for m in asked:
        zones = [z for z in ZONES if z in recorded[m]]
        if ms.zones is not None:
            zones = [z for z in ZONES if z in {x.upper() for x in ms.zones}]
        cells += [(m, z) for z in zones]
    if not cells:
        raise ConfigError("the movement evaluation has no type and zone to generate")
    return cells


def cell_clips(
    checkpoint: Checkpoint,
    movement: str,
    zone: str,
    ms: MovementSettings,
    rng: np.random.Generator,
) -> list[GeneratedClip]:
    """``ms.clips_per_cell`` clips in ``movement`` at ``zone``'s centre, as ``generate`` writes
    them (smoothed, feet planted)."""
    n, frames = int(ms.clips_per_cell), round(ms.seconds * checkpoint.fps)
    v, a = zone_centre(zone)
    values = movement_context(checkpoint.context, [v, a], movement)
    values = np.broadcast_to(values, (n, frames, len(values))).astype(np.float32)
    rows, seeds, starts = GibbsPredictor("generated", ms.gibbs).run(
        checkpoint, values, rng.spawn(n), False
    )
    rows = smooth_rows(rows, seeds, checkpoint.fps, ms.smoothing)
    names = [f"{movement}_{zone}_{i:02d}" for i in range(n)]
    motions = [
        rows_to_motion(checkpoint, rows[i], seeds[i, -1], starts[i], names[i]) for i in range(n)
    ]
    if ms.feet:
        motions, _ = clean_motions(
            motions, foot_reference(checkpoint), reference_bone_lengths(checkpoint)
        )
    labels = {"valence": float(v), "arousal": float(a), "movement": movement}
    return [
        GeneratedClip(m, dict(labels), nm, "generated")
        for m, nm in zip(motions, names, strict=True)
    ]


def _finite(body: Body) -> bool:
    return bool(np.all(np.isfinite(body.positions)) and np.abs(body.positions).max() < 1e6)


def _skate(bodies: Sequence[Body]) -> float:
    vals = [M.foot_skating(b).ratio for b in bodies]
    return float(np.mean(vals)) if vals else float("nan")


@dataclass
class TypeRecordings:
    """The recordings of one movement type: their bodies, zones and root motions, and their
    pooled mean jerk, joint speed and foot-skating ratio."""

    bodies: list[Body]
    zones: list[str | None]
    roots: list[RootMotion]
    jerk: float
    joint_speed: float
    skating: float


def recordings_by_type(clips: Sequence[LabelledMotion], offset: float) -> dict[str, TypeRecordings]:
    """The recorded clips grouped by their ``movement`` label, with their pooled figures."""
    out: dict[str, list] = {}
    for c in clips:
        v, a = c.labels.get("valence"), c.labels.get("arousal")
        zone = None if v is None or a is None else zone_code(*levels_of(np.array([v, a], float)))
        row = (to_body(c.motion, name=c.name), zone, root_motion(c.motion, offset))
        out.setdefault(clip_movement(c), []).append(row)
    result = {}
    for m, rows in out.items():
        bodies = [b for b, _, _ in rows]
        result[m] = TypeRecordings(
            bodies, [z for _, z, _ in rows], [r for _, _, r in rows], S.mean_jerk(bodies),
            S.mean_joint_speed(bodies), _skate(bodies),
        )  # fmt: skip
    return result


def score_cell(
    clips: Sequence[GeneratedClip],
    movement: str,
    zone: str,
    movement_rec: MovementRecogniser,
    affect_rec: AffectRecogniser,
    recorded: TypeRecordings,
) -> tuple[dict[str, object], list[tuple[np.ndarray, np.ndarray, np.ndarray]], list[Body]]:
    """One cell's figures, each scored clip's (commanded v, a; recognised values; levels) and
    the bodies of the clips that did not diverge."""
    bodies = [to_body(c.motion, name=c.name) for c in clips]
    good = [i for i, b in enumerate(bodies) if _finite(b)]
    table = featurise([clips[i] for i in good])
    named = []
    for i in good:
        x = movement_windows(clips[i].motion, movement_rec.offset, bodies[i])
        named.append(movement_rec.rate_windows(x)[0] if len(x) else None)
    affect = []
    for c in range(table.n_clips):
        x = table.x[table.clip == c]
        if len(x):
            values, proba = affect_rec.rate_clip(x)
            affect.append((table.y[c], values, proba.argmax(axis=1) - 1))
    ok = [bodies[i] for i in good]
    pred_zones = [zone_code(*lv) for _, _, lv in affect]
    true = levels_of(np.array([zone_centre(zone)]))[0]
    own = [b for b, z in zip(recorded.bodies, recorded.zones, strict=True) if z == zone]
    jerk = S.mean_jerk(ok)
    entry: dict[str, object] = {
        "n_clips": len(clips),
        "diverged": len(clips) - len(good),
        "movement_recognised": float(np.mean([n == movement for n in named])) if named else None,
        "recognised_as": {n: named.count(n) for n in dict.fromkeys(named) if n is not None},
        "zone_accuracy": float(np.mean([z == zone for z in pred_zones])) if affect else None,
        "valence_level_accuracy": (
            float(np.mean([lv[0] == true[0] for _, _, lv in affect])) if affect else None
        ),
        "arousal_level_accuracy": (
            float(np.mean([lv[1] == true[1] for _, _, lv in affect])) if affect else None
        ),
        "recognised_mean": np.mean([v for _, v, _ in affect], axis=0).tolist() if affect else None,
        "jerk": jerk,
        "jerk_ratio": S.ratio(jerk, recorded.jerk),
        "jerk_ratio_own_take": S.ratio(jerk, S.mean_jerk(own)) if own else None,
        "skating": _skate(ok),
        "skating_ratio": S.ratio(_skate(ok), recorded.skating),
        "stalled_share": S.stalled_share(ok, recorded.joint_speed),
    }
    return entry, affect, ok


def pooled_affect(rows: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], n_zones: int) -> dict:
    """Affect scores (zone, valence, arousal accuracies, ...) of pooled scored clips."""
    if not rows:
        return {}
    true = np.array([r[0] for r in rows], float)
    return affect_scores(
        true, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]), n_zones
    )


# -- the whole movement evaluation ---------------------------------------------------------------
def affect_reference(
    clips: Sequence[Clip],
    rng: np.random.Generator,
    corpus: str,
    recogniser: AffectRecogniser | None = None,
    progress: bool = False,
) -> Reference:
    """The affect recogniser's reference over the recordings of every movement type, each clip
    its own group: a held-out clip is rated by a recogniser trained on the others (its style's
    other movement types among them; a corpus's take groups would hold out every type at once)."""
    own = [replace(c, group=c.name) for c in clips]
    return build_reference(own, rng, corpus, recogniser=recogniser, progress=progress)


def held_out_by_type(held: HeldOut, movement_of: Mapping[str, str], n_zones: int) -> dict:
    """The affect recogniser's held-out clip scores per movement type (its ceiling there)."""
    ids = [str(i) for i in held.clip_ids.tolist()]
    out: dict[str, dict] = {}
    for m in dict.fromkeys(movement_of[i] for i in ids if i in movement_of):
        sel = np.array([movement_of.get(i) == m for i in ids])
        scores = affect_scores(
            held.clip_true[sel], held.clip_values[sel], held.clip_levels[sel], n_zones
        )
        out[m] = {**scores, "n_clips": int(sel.sum())}
    return out


def type_summary(
    cells: Mapping[str, Mapping], rows: list, bodies: list[Body], rec: TypeRecordings, n_zones: int
) -> dict[str, object]:
    """A type's figures with its zones pooled."""
    named: dict[str, int] = {}
    for e in cells.values():
        for k, n in e["recognised_as"].items():
            named[k] = named.get(k, 0) + n
    n_named = sum(named.values())
    movement = next(iter(cells.values()))["movement"] if cells else ""
    return {
        "n_clips": int(sum(e["n_clips"] for e in cells.values())),
        "diverged": int(sum(e["diverged"] for e in cells.values())),
        "zones": len(cells),
        "movement_recognised": named.get(movement, 0) / n_named if n_named else None,
        "recognised_as": named,
        "affect": pooled_affect(rows, n_zones),
        "jerk_ratio": S.ratio(S.mean_jerk(bodies), rec.jerk),
        "jerk_ratio_max": max((e["jerk_ratio"] for e in cells.values()), default=None),
        "skating": _skate(bodies),
        "recorded_skating": rec.skating,
        "skating_ratio": S.ratio(_skate(bodies), rec.skating),
        "stalled_share": S.stalled_share(bodies, rec.joint_speed),
        "recorded_clips": len(rec.bodies),
    }
