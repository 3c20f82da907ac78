"""``affectmotion evaluate``: score a model, or any set of motion files, against the recordings.

    affectmotion evaluate --model M [--corpus NAME] [--data DIR] --out DIR [--seed S]
        [--clips-per-zone N] [--seconds T] [--holdout-zone Z] [--baselines LIST] [--crbm CKPT]
    affectmotion evaluate --files A/*.bvh [B/*.csv ...] [--labels labels.csv] [--corpus NAME]
        [--data DIR] --out DIR [--seed S]

Both write ``report.json`` and a self-contained ``report.html`` in ``--out``, plus the affect
recogniser (``recogniser.npz``, reusable with ``--recogniser``). The recogniser is trained on the
corpus's recorded clips only; its held-out accuracy is reported as the ceiling.
"""

from __future__ import annotations

import argparse
import glob
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from affectmotion.cli.argtypes import positive_float as _positive_float
from affectmotion.cli.argtypes import positive_int as _positive_int
from affectmotion.errors import ConfigError

DEFAULT_CORPUS = "bandai-walk"
BASELINES = ("repeat-last", "linear-ar")
ALL_BASELINES = (*BASELINES, "crbm")


def _expand(patterns: list[str]) -> list[Path]:
    """Paths as given; a pattern the shell did not expand is globbed here."""
    out: list[Path] = []
    for p in patterns:
        if Path(p).exists():
            out.append(Path(p))
            continue
        hits = sorted(glob.glob(p))
        if not hits:
            raise ConfigError(f"--files: no file matches {p!r}")
        out += [Path(h) for h in hits]
    return out


def _say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(text, file=sys.stderr)


def _reference(args: argparse.Namespace, corpus: str, fps: float, rng: np.random.Generator):
    from affectmotion.corpus import load_corpus
    from affectmotion.evaluate.protocol import build_reference
    from affectmotion.evaluate.recogniser import AffectRecogniser

    progress = not args.quiet
    clips = load_corpus(corpus, args.data, fps=fps, labelled_only=True, progress=progress)
    rec = AffectRecogniser.load(args.recogniser) if args.recogniser else None
    ref = build_reference(clips, rng, corpus, recogniser=rec, progress=progress)
    return clips, ref


def _finish(args, ref, sets, tables, meta, transitions=()) -> int:
    from affectmotion.evaluate.protocol import assemble_report, set_plot_data
    from affectmotion.evaluate.report import write_report

    report = assemble_report(ref, sets, meta, transitions)
    out = Path(args.out)
    json_path, html_path = write_report(out, report, set_plot_data(ref, tables))
    ref.recogniser.save(out / "recogniser.npz")
    ho = report["recogniser"]["held_out"]
    lines = [
        f"recogniser (held-out recordings): arousal {ho['arousal']['accuracy']:.2f}, "
        f"valence {ho['valence']['accuracy']:.2f}, zone {ho['zone']['accuracy']:.2f}"
    ]
    for s in sets:
        aff = s.get("affect")
        if aff:
            lines.append(
                f"{s['name']}: zone {aff['zone']['accuracy']:.2f}, valence "
                f"{aff['valence']['accuracy']:.2f}, arousal {aff['arousal']['accuracy']:.2f}, "
                f"FID {s.get('overall', {}).get('fid', float('nan')):.2f}, "
                f"foot skating {s['foot_skating']['ratio']:.3f}"
            )
    for w in report["warnings"]:
        lines.append(f"warning: {w}")
    lines.append(f"wrote {json_path} and {html_path}")
    print("\n".join(lines))
    return 0


def cmd_files(args: argparse.Namespace) -> int:
    from affectmotion.evaluate.protocol import (
        featurise,
        load_files,
        read_labels,
        score_clips,
        score_recorded,
    )

    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    paths = _expand(args.files)
    labels = read_labels(args.labels) if args.labels else None
    clips = load_files(
        paths,
        labels,
        Path(args.labels).parent if args.labels else None,
        csv_fps=args.csv_fps,
        skeleton=args.skeleton,
        progress=not args.quiet,
    )
    corpus = args.corpus or DEFAULT_CORPUS
    ref_clips, ref = _reference(args, corpus, 30.0, rng)
    overlap = sorted({c.name for c in clips} & {c.name for c in ref_clips})
    table = featurise(clips, progress=not args.quiet, desc="file features")
    name = args.name or "files"
    scored = score_clips(ref, table, rng, name, progress=not args.quiet)
    recorded = score_recorded(ref, rng)
    meta = {
        "title": f"{len(clips)} files against {corpus}",
        "mode": "files",
        "corpus": corpus,
        "seed": args.seed,
        "files": len(clips),
        "labelled": int(sum(c.labels.get("valence") is not None for c in clips)),
        "seconds": round(time.perf_counter() - t0, 1),
        "command": _command_line(args),
    }
    sets = [recorded, scored]
    if overlap:
        scored.setdefault("notes", []).append(
            f"{len(overlap)} file(s) are clips of the reference corpus: the recogniser was "
            "trained on them, so their recognition is optimistic"
        )
    code = _finish(args, ref, sets, {name: table}, meta)
    if overlap:
        print(
            f"warning: {len(overlap)} file(s) are part of {corpus}; the recogniser saw them in "
            "training",
            file=sys.stderr,
        )
    return code


def cmd_model(args: argparse.Namespace) -> int:
    from affectmotion.corpus.tempo import label_like
    from affectmotion.evaluate import generation as G
    from affectmotion.evaluate.protocol import featurise, score_clips, score_recorded
    from affectmotion.model.checkpoint import load_checkpoint

    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    progress = not args.quiet
    ckpt = load_checkpoint(args.model)
    if ckpt.representation is None:
        raise ConfigError(f"{args.model}: this checkpoint has no representation to make motion")
    corpus = args.corpus or ckpt.meta.get("corpus") or DEFAULT_CORPUS
    fps = float(getattr(ckpt.representation, "fps_", 30.0))
    ref_clips, ref = _reference(args, corpus, fps, rng)
    label_like(ckpt, ref_clips)  # a tempo model's training set needs its clips' tempo
    baselines = [b for b in (args.baselines or "").split(",") if b]
    for b in baselines:
        if b not in ALL_BASELINES:
            raise ConfigError(
                f"--baselines: unknown baseline {b!r} (use {', '.join(ALL_BASELINES)})"
            )
    if "crbm" in baselines and args.crbm:
        raise ConfigError("give --crbm CKPT or the 'crbm' baseline (which trains one), not both")
    model_name = "generated"
    if args.holdout_zone:
        zone = args.holdout_zone.upper()
        _say(
            args, f"training a model without zone {zone} ({args.holdout_epochs or 'config'} epochs)"
        )
        ckpt = G.train_without_zone(
            ckpt, ref_clips, zone, np.random.default_rng([args.seed, 1]), args.holdout_epochs,
            progress,
        )  # fmt: skip
        model_name = f"generated (no {zone} in training)"
    zones = list(G.ZONE_ORDER)
    n_frames = round(args.seconds * fps)
    predictors = [G.GibbsPredictor(model_name, args.gibbs)]
    for b in baselines:
        if b == "crbm":
            continue
        predictors.append(
            G.repeat_last_baseline(ckpt)
            if b == "repeat-last"
            else G.linear_ar_baseline(ckpt, ref_clips)
        )
    crbm = None
    if args.crbm:
        crbm = load_checkpoint(args.crbm)
        if getattr(crbm.model, "kind", "") != "crbm":
            raise ConfigError(f"--crbm {args.crbm}: not a CRBM checkpoint")
    elif "crbm" in baselines:
        from affectmotion.model.checkpoint import save_checkpoint

        _say(args, f"training the CRBM baseline ({args.crbm_epochs} epochs)")
        crbm = G.train_crbm_baseline(
            ckpt, ref_clips, np.random.default_rng([args.seed, 2]), args.crbm_epochs, progress
        )
        saved = save_checkpoint(Path(args.out) / "crbm.npz", crbm)
        _say(args, f"saved the CRBM baseline to {saved} (reuse it with --crbm)")
    sets, tables = [score_recorded(ref, rng)], {}
    gen_rngs = rng.spawn(len(predictors) + 2)
    for pred, prng in zip(predictors, gen_rngs, strict=False):
        _say(
            args,
            f"{pred.name}: {args.clips_per_zone} clips x {len(zones)} zones, {args.seconds:g} s",
        )
        clips = G.zone_set(ckpt, pred, zones, args.clips_per_zone, n_frames, prng, progress)
        table = featurise(clips, progress=progress, desc=f"{pred.name} features")
        sets.append(score_clips(ref, table, rng, pred.name, progress))
        tables[pred.name] = table
    if crbm is not None:
        pred = G.GibbsPredictor("crbm", args.gibbs)
        clips = G.zone_set(crbm, pred, zones, args.clips_per_zone, n_frames, gen_rngs[-2], progress)
        table = featurise(clips, progress=progress, desc="crbm features")
        sets.append(score_clips(ref, table, rng, "crbm", progress))
        tables["crbm"] = table
    transitions = []
    if args.transitions > 0:
        hold, ramp, after = 4.0, 1.0, 5.0
        _say(args, f"transitions: {len(G.DEFAULT_TRANSITIONS)} x {args.transitions} streams")
        tclips = G.transition_set(
            ckpt, G.GibbsPredictor(model_name, args.gibbs), G.DEFAULT_TRANSITIONS,
            args.transitions, hold, ramp, after, gen_rngs[-1], progress,
        )  # fmt: skip
        transitions = G.analyse_transitions(ref.recogniser, tclips, hold, ramp, progress)
    if args.holdout_zone:
        zone = args.holdout_zone.upper()
        for s in sets[1:2]:
            entry = s.get("per_zone", {}).get(zone, {})
            s.setdefault("notes", []).append(
                f"zone {zone} was left out of training: its row tests generalisation to an "
                f"unseen zone ({entry.get('n_clips', 0)} clips scored, "
                f"{entry.get('diverged', 0)} diverged)"
            )
    meta = {
        "title": f"{Path(args.model).name} on {corpus}",
        "mode": "model",
        "model": str(args.model),
        "corpus": corpus,
        "seed": args.seed,
        "clips_per_zone": args.clips_per_zone,
        "seconds_per_clip": args.seconds,
        "gibbs": args.gibbs,
        "holdout_zone": args.holdout_zone,
        "seconds": round(time.perf_counter() - t0, 1),
        "command": _command_line(args),
    }
    return _finish(args, ref, sets, tables, meta, transitions)


def cmd_evaluate(args: argparse.Namespace) -> int:
    if args.model and args.files:
        raise ConfigError("give either --model M or --files FILE... (not both)")
    if args.files:
        return cmd_files(args)
    from affectmotion.pretrained import resolve_model

    args.model = str(resolve_model(args.model))  # a clear error when none is installed
    return cmd_model(args)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="score a model or a set of motion files against the recordings",
        description="Automatic evaluation of affect control and motion quality. With --model, "
        "generate clips per zone (and transitions) from the model's seeds and score them; "
        "with --files, score any motion files. Writes report.json and report.html to --out.",
    )
    p.add_argument(
        "--model", metavar="M", help="checkpoint to evaluate (default: the pretrained model)"
    )
    p.add_argument("--files", nargs="+", metavar="FILE", help="motion files (.bvh, .csv)")
    p.add_argument("--labels", metavar="CSV", help="file,valence,arousal (or file,zone) per file")
    p.add_argument("--corpus", metavar="NAME", help=f"reference recordings (default: the "
                   f"model's corpus, else {DEFAULT_CORPUS})")  # fmt: skip
    p.add_argument("--data", metavar="DIR", default=None, help="data root")
    p.add_argument("--out", metavar="DIR", required=True, help="folder for the report")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--clips-per-zone",
        dest="clips_per_zone",
        type=_positive_int,
        default=8,
        help="generated clips per zone (default 8)",
    )
    p.add_argument("--seconds", type=_positive_float, default=8.0, help="length of each clip")
    p.add_argument("--gibbs", type=_positive_int, default=30, help="Gibbs steps per frame")
    p.add_argument(
        "--transitions", type=int, default=4, metavar="N",
        help="streams per transition schedule (0: none)",
    )  # fmt: skip
    p.add_argument("--holdout-zone", dest="holdout_zone", metavar="Z",
                   help="retrain the model without zone Z and test generating it")  # fmt: skip
    p.add_argument(
        "--holdout-epochs",
        dest="holdout_epochs",
        type=_positive_int,
        default=None,
        help="epochs for the --holdout-zone model (default: the model's config)",
    )
    p.add_argument("--baselines", default=",".join(BASELINES),
                   help="comma-separated baselines: repeat-last, linear-ar (default both), "
                   "crbm (trains one; slow) or '' for none")  # fmt: skip
    p.add_argument("--crbm", metavar="CKPT", help="a trained CRBM baseline checkpoint")
    p.add_argument(
        "--crbm-epochs",
        dest="crbm_epochs",
        type=_positive_int,
        default=10,
        help="epochs for the 'crbm' baseline trained here (it is saved as OUT/crbm.npz; a fair "
        "CRBM needs the FCRBM's training budget: train it once, then pass --crbm)",
    )
    p.add_argument("--recogniser", metavar="NPZ", help="reuse a saved recogniser")
    p.add_argument("--name", help="name of the scored file set in the report")
    p.add_argument("--csv-fps", dest="csv_fps", type=_positive_float, default=None,
                   help="frame rate of position CSV files (default 120)")  # fmt: skip
    p.add_argument("--skeleton", metavar="SKEL", help=".skel file for position CSVs")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_evaluate)


_FLAGS = (
    "model", "files", "labels", "corpus", "data", "out", "seed", "clips_per_zone", "seconds",
    "gibbs", "transitions", "holdout_zone", "holdout_epochs", "baselines", "crbm", "crbm_epochs",
    "recogniser",
    "name", "csv_fps", "skeleton",
)  # fmt: skip


def _command_line(args: argparse.Namespace) -> str:
    """The options this run used, as a command line (for the report)."""
    parts = ["affectmotion", "evaluate"]
    for key in _FLAGS:
        value = getattr(args, key, None)
        if value is None or value is False:
            continue
        if key == "files" and len(value) > 6:
            value = [*value[:6], f"... ({len(value)} files)"]
        flag = "--" + key.replace("_", "-")
        parts.append(flag)
        parts += [str(v) for v in value] if isinstance(value, list) else [str(value)]
    return " ".join(shlex.quote(p) for p in parts)
