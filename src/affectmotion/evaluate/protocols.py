"""Whole evaluation runs, as library calls: ``affectmotion evaluate --model`` and ``--files``.

:func:`evaluate_model` generates clips per zone (and transitions) from a checkpoint and from
baselines; :func:`evaluate_files` reads any motion files (with a label CSV). Both score their sets
against a corpus's recordings (:mod:`~affectmotion.evaluate.scoring`) and write ``report.json``,
``report.html`` and the recogniser (``recogniser.npz``, reusable as ``recogniser=``) into the
output folder. The recogniser is trained on the corpus's recorded clips only; its held-out
accuracy is the ceiling every set is read against. The same settings and seed give the same
report.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from affectmotion.affect import EVALUATION_TRANSITIONS, ZONES
from affectmotion.corpus import Clip, load_corpus
from affectmotion.corpus.labels import label_for, read_labels
from affectmotion.corpus.tempo import label_like
from affectmotion.errors import ConfigError
from affectmotion.evaluate import generation as G
from affectmotion.evaluate.assembly import assemble_report, set_plot_data, summary_lines
from affectmotion.evaluate.movement_report import movement_summary_lines
from affectmotion.evaluate.recogniser import AffectRecogniser
from affectmotion.evaluate.report import write_report
from affectmotion.evaluate.scoring import (
    Reference,
    build_reference,
    score_clips,
    score_recorded,
    seed_variety,
)
from affectmotion.evaluate.table import ClipFeatures, featurise
from affectmotion.mocap.files import read_motion
from affectmotion.model.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from affectmotion.model.crbm import CRBM
from affectmotion.model.mlp import MLP
from affectmotion.pretrained import default_model_path, resolve_model
from affectmotion.training import train_crbm_baseline, train_mlp_baseline, train_without_zone

DEFAULT_CORPUS = "bandai-walk"
BASELINES = ("repeat-last", "linear-ar")
ALL_BASELINES = (*BASELINES, "crbm", "mlp")
#: pairs of clips per zone continuing one seed window each, and their length (seed variety)
VARIETY_PAIRS = 2
VARIETY_SECONDS = 4.0
#: seconds of a transition stream: the first zone held, the ramp, the second zone held
TRANSITION_HOLD_S, TRANSITION_RAMP_S, TRANSITION_AFTER_S = 4.0, 1.0, 5.0
#: the shipped MLP baseline of the default model (next to it in the package), and the steps an
#: MLP baseline trained here takes
SHIPPED_MLP, MLP_STEPS = "mlp-bandai-walk.npz", 16000

Log = Callable[[str], None]


@dataclass(frozen=True)
class EvaluationSettings:
    """What every evaluation run takes.

    Attributes:
        out: folder for the report (created if needed).
        corpus: the reference recordings (default: the model's corpus, else bandai-walk).
        data: data root (default: ``$AFFECTMOTION_DATA``).
        seed: random seed of the whole run.
        recogniser: a saved recogniser to reuse instead of training one.
        progress: show progress bars.
        command: the command line of the run, recorded in the report.
    """

    out: Path
    corpus: str | None = None
    data: str | Path | None = None
    seed: int = 0
    recogniser: str | Path | None = None
    progress: bool = False
    command: str = ""


@dataclass(frozen=True)
class GenerationSettings:
    """What :func:`evaluate_model` generates: ``clips_per_zone`` clips of ``seconds`` in every
    zone with ``gibbs`` steps per frame, ``transitions`` streams per transition schedule (0:
    none), the ``baselines`` (of :data:`ALL_BASELINES`; None: :data:`BASELINES`, and ``mlp``
    too where the shipped MLP was trained from the model evaluated; ``crbm`` trains one for
    ``crbm_epochs`` unless a ``crbm`` checkpoint is given; ``mlp`` the ``mlp`` checkpoint if
    given, else for the default model its shipped MLP, else one trained for ``mlp_steps`` (default
    :data:`MLP_STEPS`; given, it always trains one); an ``mlp`` checkpoint alone adds it too),
    and optionally a model retrained without ``holdout_zone`` (``holdout_epochs``, default: the
    model's config). Every set is made alike into what ``generate`` writes by default: rows
    smoothed (``smoothing``) and, with ``feet``, feet planted; with ``paper_frames`` the model's
    own frames as they are (the paper's procedure, the same draws) are scored as one more set."""

    clips_per_zone: int = 8
    seconds: float = 8.0
    gibbs: int = 30
    transitions: int = 4
    holdout_zone: str | None = None
    holdout_epochs: int | None = None
    baselines: tuple[str, ...] | None = None
    crbm: str | Path | None = None
    crbm_epochs: int = 10
    mlp: str | Path | None = None
    mlp_steps: int | None = None
    smoothing: str = "zero-phase"
    feet: bool = True
    paper_frames: bool = True


@dataclass
class Evaluation:
    """A finished run: the report's data, the files written, and the scored files that are
    clips of the reference corpus (their recognition is optimistic)."""

    report: dict[str, object]
    json_path: Path
    html_path: Path
    overlap: list[str] = field(default_factory=list)

    def summary_lines(self) -> list[str]:
        """What the command prints: the headline figures, the warnings, the files written."""
        meta = self.report.get("meta")
        movement = isinstance(meta, dict) and meta.get("mode") == "movement"
        lines = movement_summary_lines(self.report) if movement else summary_lines(self.report)
        return [*lines, f"wrote {self.json_path} and {self.html_path}"]


def _say(log: Log | None, text: str) -> None:
    if log is not None:
        log(text)


def _reference(
    settings: EvaluationSettings, corpus: str, fps: float, rng: np.random.Generator
) -> tuple[list[Clip], Reference]:
    """The corpus's labelled recordings at ``fps`` and the reference built from them."""
    progress = settings.progress
    clips = load_corpus(corpus, settings.data, fps=fps, labelled_only=True, progress=progress)
    rec = AffectRecogniser.load(settings.recogniser) if settings.recogniser else None
    return clips, build_reference(clips, rng, corpus, recogniser=rec, progress=progress)


def _finish(
    settings: EvaluationSettings,
    ref: Reference,
    sets: Sequence[Mapping],
    tables: Mapping[str, ClipFeatures],
    meta: Mapping,
    transitions: Sequence[Mapping] = (),
    overlap: Sequence[str] = (),
) -> Evaluation:
    """Assemble and write the report and the recogniser."""
    report = assemble_report(ref, sets, meta, transitions)
    out = Path(settings.out)
    json_path, html_path = write_report(out, report, set_plot_data(ref, tables))
    ref.recogniser.save(out / "recogniser.npz")
    return Evaluation(report, json_path, html_path, list(overlap))


def load_files(
    paths: Sequence[str | Path],
    labels: Mapping[str, tuple[float, float]] | None = None,
    labels_base: Path | None = None,
    csv_fps: float | None = None,
    skeleton: str | Path | None = None,
    progress: bool = False,
) -> list[Clip]:
    """Motion files (BVH, or position CSV with a ``.skel``) as clips, labelled from ``labels``
    (keyed by path, path relative to ``labels_base``, file name or stem; see
    :func:`~affectmotion.corpus.labels.label_for`), each its own group."""
    clips = []
    for p in tqdm(list(paths), "reading files", disable=not progress, leave=False):
        p = Path(p)
        motion = read_motion(p, skeleton, csv_fps)
        va = label_for(p, labels, labels_base) if labels else None
        lab: dict[str, float | str | None] = {"valence": None, "arousal": None}
        if va is not None:
            lab = {"valence": float(va[0]), "arousal": float(va[1])}
        clips.append(Clip(motion, lab, p.stem, group=str(p)))
    if labels and all(c.labels["valence"] is None for c in clips):
        raise ConfigError("no file matches a row of the labels (match by path, file name or stem)")
    return clips


def evaluate_files(
    paths: Sequence[str | Path],
    settings: EvaluationSettings,
    labels: str | Path | None = None,
    name: str | None = None,
    csv_fps: float | None = None,
    skeleton: str | Path | None = None,
) -> Evaluation:
    """Score motion files against the recordings of ``settings.corpus`` (default bandai-walk).

    ``labels``: a label CSV (:mod:`affectmotion.corpus.labels`) giving the commanded (or true)
    affect of the files; ``name``: the set's name in the report (default ``files``);
    ``csv_fps``/``skeleton``: for position CSVs.
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    progress = settings.progress
    label_map = read_labels(labels) if labels else None
    base = Path(labels).parent if labels else None
    clips = load_files(paths, label_map, base, csv_fps, skeleton, progress)
    corpus = settings.corpus or DEFAULT_CORPUS
    ref_clips, ref = _reference(settings, corpus, 30.0, rng)
    overlap = sorted({c.name for c in clips} & {c.name for c in ref_clips})
    table = featurise(clips, progress=progress, desc="file features")
    name = name or "files"
    scored = score_clips(ref, table, rng, name, progress=progress)
    recorded = score_recorded(ref, rng)
    meta = {
        "title": f"{len(clips)} files against {corpus}",
        "mode": "files",
        "corpus": corpus,
        "seed": settings.seed,
        "files": len(clips),
        "labelled": int(sum(c.labels.get("valence") is not None for c in clips)),
        "seconds": round(time.perf_counter() - t0, 1),
        "command": settings.command,
    }
    if overlap:
        scored.setdefault("notes", []).append(
            f"{len(overlap)} file(s) are clips of the reference corpus: the recogniser was "
            "trained on them, so their recognition is optimistic"
        )
    return _finish(settings, ref, [recorded, scored], {name: table}, meta, overlap=overlap)


def _check_baselines(gen: GenerationSettings) -> None:
    for b in gen.baselines:
        if b not in ALL_BASELINES:
            raise ConfigError(
                f"--baselines: unknown baseline {b!r} (use {', '.join(ALL_BASELINES)})"
            )
    if "crbm" in gen.baselines and gen.crbm:
        raise ConfigError("give --crbm CKPT or the 'crbm' baseline (which trains one), not both")
    if gen.mlp and gen.mlp_steps is not None:
        raise ConfigError("give --mlp CKPT or --mlp-steps (which trains one), not both")


def _load_mlp(path: str | Path) -> Checkpoint:
    """An MLP baseline checkpoint (``--mlp``), ConfigError for any other model kind."""
    mlp = load_checkpoint(path)
    if not isinstance(mlp.model, MLP):
        raise ConfigError(f"--mlp {path}: not an MLP checkpoint (kind {mlp.model.kind})")
    return mlp


def default_baselines(model: Path) -> tuple[str, ...]:
    """The baselines evaluated when none are named: :data:`BASELINES`, and ``mlp`` where the
    shipped MLP was trained from ``model`` (the default model)."""
    fits = _shipped_mlp(model, GenerationSettings(baselines=("mlp",))) is not None
    return (*BASELINES, *(("mlp",) if fits else ()))


def shipped_mlp_for(model: str | Path) -> Path | None:
    """The shipped MLP baseline when ``model`` is the default model it was trained from
    (None for any other model, or when it is not installed)."""
    default = default_model_path()
    shipped = default.parent / SHIPPED_MLP
    if Path(model).resolve() != default.resolve() or not shipped.is_file():
        return None
    return shipped


def baseline_predictors(
    model: str | Path, ckpt: Checkpoint, clips: Sequence[Clip]
) -> list[tuple[G.Predictor, Checkpoint]]:
    """The default baselines of ``model`` as (predictor, checkpoint it runs on): repeat-last,
    linear AR fitted on ``clips`` (the checkpoint's training clips among them) and, for the
    default model, the shipped MLP."""
    out: list[tuple[G.Predictor, Checkpoint]] = [
        (G.repeat_last_baseline(ckpt), ckpt),
        (G.linear_ar_baseline(ckpt, clips), ckpt),
    ]
    mlp = shipped_mlp_for(model)
    if mlp is not None:
        out.append((G.GibbsPredictor("mlp"), _load_mlp(mlp)))
    return out


def _shipped_mlp(model: Path, gen: GenerationSettings) -> Path | None:
    """The shipped MLP when the baselines name ``mlp`` without ``mlp_steps`` and ``model`` is
    the default model (None otherwise, or when it is not installed)."""
    if "mlp" not in gen.baselines or gen.mlp_steps is not None:
        return None
    return shipped_mlp_for(model)


def _mlp_baseline(
    gen: GenerationSettings,
    settings: EvaluationSettings,
    ckpt: Checkpoint,
    ref_clips: Sequence[Clip],
    log: Log | None,
) -> Checkpoint | None:
    """The MLP baseline's checkpoint trained (and saved as OUT/mlp.npz) when the baselines name
    ``mlp``; None otherwise."""
    if "mlp" not in gen.baselines:
        return None
    steps = MLP_STEPS if gen.mlp_steps is None else int(gen.mlp_steps)
    _say(log, f"training the MLP baseline ({steps} steps)")
    rng = np.random.default_rng([settings.seed, 3])
    mlp = train_mlp_baseline(ckpt, ref_clips, rng, steps, progress=settings.progress)
    saved = save_checkpoint(Path(settings.out) / "mlp.npz", mlp)
    _say(log, f"saved the MLP baseline to {saved} (reuse it with --mlp)")
    return mlp


def evaluate_model(
    model: str | Path | None,
    settings: EvaluationSettings,
    gen: GenerationSettings | None = None,
    log: Log | None = None,
) -> Evaluation:
    """Generate from a checkpoint (a path or a shipped model's name; None: the pretrained
    model) and its baselines, and score every set against the recordings.

    ``log`` receives a line for each long step (training, generating a set).
    """
    gen = GenerationSettings() if gen is None else gen
    path = resolve_model(model)
    if gen.baselines is None:
        gen = replace(gen, baselines=default_baselines(path))
    _check_baselines(gen)
    t0 = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    progress = settings.progress
    ckpt = load_checkpoint(path)
    if ckpt.representation is None:
        raise ConfigError(f"{path}: this checkpoint has no representation to make motion")
    mlp_path = gen.mlp or _shipped_mlp(path, gen)
    loaded_mlp = _load_mlp(mlp_path) if mlp_path else None  # a wrong file fails before the work
    if loaded_mlp is not None and not gen.mlp:
        _say(log, f"MLP baseline: the shipped {mlp_path} (--mlp-steps N trains one instead)")
    corpus = settings.corpus or ckpt.meta.corpus or DEFAULT_CORPUS
    fps = ckpt.fps
    ref_clips, ref = _reference(settings, corpus, fps, rng)
    # a tempo model's training set needs its clips' tempo
    label_like(ckpt.context, ckpt.meta.tempo_scale, ref_clips)
    model_name = "generated"
    if gen.holdout_zone:
        zone = gen.holdout_zone.upper()
        _say(log, f"training a model without zone {zone} ({gen.holdout_epochs or 'config'} epochs)")
        ckpt = train_without_zone(
            ckpt, ref_clips, zone, np.random.default_rng([settings.seed, 1]), gen.holdout_epochs,
            progress,
        )  # fmt: skip
        model_name = f"generated (no {zone} in training)"
    zones = list(ZONES)
    n_frames = round(gen.seconds * fps)
    predictors = [G.GibbsPredictor(model_name, gen.gibbs)]
    for b in gen.baselines:
        if b == "repeat-last":
            predictors.append(G.repeat_last_baseline(ckpt))
        elif b == "linear-ar":
            predictors.append(G.linear_ar_baseline(ckpt, ref_clips))
    crbm = None
    if gen.crbm:
        crbm = load_checkpoint(gen.crbm)
        if not isinstance(crbm.model, CRBM):
            raise ConfigError(f"--crbm {gen.crbm}: not a CRBM checkpoint")
    elif "crbm" in gen.baselines:
        _say(log, f"training the CRBM baseline ({gen.crbm_epochs} epochs)")
        crbm = train_crbm_baseline(
            ckpt, ref_clips, np.random.default_rng([settings.seed, 2]), gen.crbm_epochs, progress
        )
        saved = save_checkpoint(Path(settings.out) / "crbm.npz", crbm)
        _say(log, f"saved the CRBM baseline to {saved} (reuse it with --crbm)")
    mlp = loaded_mlp or _mlp_baseline(gen, settings, ckpt, ref_clips, log)
    sets, tables = [score_recorded(ref, rng)], {}
    gen_rngs = rng.spawn(len(predictors) + 2)
    post = (gen.smoothing, gen.feet)  # what generate writes; the paper's frames: neither
    runs = [(p, ckpt, r, post) for p, r in zip(predictors, gen_rngs, strict=False)]
    if gen.paper_frames and post != ("none", False):  # the same draws, frames as they are
        paper = G.GibbsPredictor(f"{model_name} (paper frames)", gen.gibbs)
        runs.insert(1, (paper, ckpt, G.same_draws(gen_rngs[0]), ("none", False)))
    if crbm is not None:
        runs.append((G.GibbsPredictor("crbm", gen.gibbs), crbm, gen_rngs[-2], post))
    if mlp is not None:  # seeded with the same windows as the model's own set
        runs.append((G.GibbsPredictor("mlp", gen.gibbs), mlp, G.same_draws(gen_rngs[0]), post))
    for pred, source, prng, (smoothing, feet) in runs:
        _say(
            log, f"{pred.name}: {gen.clips_per_zone} clips x {len(zones)} zones, {gen.seconds:g} s"
        )
        clips = G.zone_set(
            source, pred, zones, gen.clips_per_zone, n_frames, prng, progress, smoothing, feet
        )
        table = featurise(clips, progress=progress, desc=f"{pred.name} features")
        sets.append(score_clips(ref, table, rng, pred.name, progress))
        tables[pred.name] = table
        pairs = G.seed_pairs(
            source, pred, zones, VARIETY_PAIRS, round(VARIETY_SECONDS * fps), prng.spawn(1)[0],
            smoothing, feet,
        )  # fmt: skip
        sets[-1]["seed_variety"] = seed_variety(ref, featurise(pairs, desc="variety features"))
    transitions = []
    if gen.transitions > 0:
        hold, ramp, after = TRANSITION_HOLD_S, TRANSITION_RAMP_S, TRANSITION_AFTER_S
        _say(log, f"transitions: {len(EVALUATION_TRANSITIONS)} x {gen.transitions} streams")
        tclips = G.transition_set(
            ckpt, G.GibbsPredictor(model_name, gen.gibbs), EVALUATION_TRANSITIONS,
            gen.transitions, hold, ramp, after, gen_rngs[-1], progress, *post,
        )  # fmt: skip
        transitions = G.analyse_transitions(ref.recogniser, tclips, hold, ramp, progress)
    if gen.holdout_zone:
        zone = gen.holdout_zone.upper()
        for s in sets[1:2]:
            entry = s.get("per_zone", {}).get(zone, {})
            s.setdefault("notes", []).append(
                f"zone {zone} was left out of training: its row tests generalisation to an "
                f"unseen zone ({entry.get('n_clips', 0)} clips scored, "
                f"{entry.get('diverged', 0)} diverged)"
            )
    meta = {
        "title": f"{Path(path).name} on {corpus}",
        "mode": "model",
        "model": str(path),
        "corpus": corpus,
        "seed": settings.seed,
        "clips_per_zone": gen.clips_per_zone,
        "seconds_per_clip": gen.seconds,
        "gibbs": gen.gibbs,
        "smoothing": gen.smoothing,
        "feet": gen.feet,
        "holdout_zone": gen.holdout_zone,
        **({"mlp": str(mlp_path)} if mlp_path else {}),
        "seconds": round(time.perf_counter() - t0, 1),
        "command": settings.command,
    }
    return _finish(settings, ref, sets, tables, meta, transitions)
