"""``affectmotion study``: prepare, serve, export and analyze a perceptual study."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from affectmotion.apps.study.manifest import SOURCE_KINDS, load_manifest
from affectmotion.errors import ConfigError

ADMIN_ENV = "AFFECTMOTION_STUDY_ADMIN_TOKEN"


def _db(args: argparse.Namespace) -> Path:
    return Path(args.db) if args.db else Path(args.study_dir) / "study.sqlite"


def _kinds(text: str) -> list[str]:
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in SOURCE_KINDS]
    if bad or not kinds:
        raise ConfigError(f"--kinds {text!r}: use a comma list of {', '.join(SOURCE_KINDS)}")
    return kinds


def cmd_prepare(args: argparse.Namespace) -> int:
    from affectmotion.apps.study.labels import read_label_csv
    from affectmotion.apps.study.prepare import collect_clip_paths, prepare_study

    labels = read_label_csv(args.labels) if args.labels else None
    specs = [s for group in (args.clips or []) for s in group]
    if not specs:
        if not labels:
            raise ConfigError("give --clips DIR_OR_LIST (or a --labels CSV listing the clips)")
        paths = sorted(labels)
    else:
        exclude = [args.labels] if args.labels else []
        paths = collect_clip_paths(specs, exclude=exclude)
    manifest = prepare_study(
        paths,
        args.out,
        rng=np.random.default_rng(args.seed),
        labels=labels,
        default_kind=args.kind,
        video_format=args.format,
        fps=args.fps,
        max_seconds=args.max_seconds,
        force=args.force,
    )
    kinds = {k: sum(c.source_kind == k for c in manifest.clips) for k in SOURCE_KINDS}
    print(
        f"prepared {len(manifest.clips)} clips ("
        + ", ".join(f"{n} {k}" for k, n in kinds.items())
        + f") in {args.out}"
    )
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from affectmotion.apps.study.server import run_server

    token = args.admin_token or os.environ.get(ADMIN_ENV) or None
    run_server(
        args.study_dir,
        _db(args),
        host=args.host,
        port=args.port,
        admin_token=token,
        seed=args.seed,
    )
    return 0


def _load(args: argparse.Namespace):
    from affectmotion.apps.study.storage import read_ratings

    return load_manifest(args.study_dir), read_ratings(_db(args))


def cmd_export(args: argparse.Namespace) -> int:
    from affectmotion.apps.study.report import write_ratings_csv

    manifest, ratings = _load(args)
    write_ratings_csv(args.out, manifest, ratings)
    print(f"wrote {len(ratings)} ratings to {args.out}")
    return 0


def _write_labels(args: argparse.Namespace, manifest, ratings, out: str) -> None:
    from affectmotion.apps.study.report import write_ratings_as_labels

    path, n = write_ratings_as_labels(
        out, manifest, ratings, kinds=_kinds(args.kinds), min_ratings=args.min_ratings
    )
    print(f"wrote perceived valence/arousal of {n} clips to {path}")


def cmd_analyze(args: argparse.Namespace) -> int:
    from affectmotion.apps.study.report import write_analysis

    manifest, ratings = _load(args)
    if not ratings:
        raise ConfigError(f"{_db(args)}: no ratings yet")
    paths = write_analysis(args.out, manifest, ratings)
    print(f"analysed {len(ratings)} ratings: " + ", ".join(str(p) for p in paths.values()))
    if args.ratings_as_labels:
        _write_labels(args, manifest, ratings, args.ratings_as_labels)
    return 0


def cmd_labels(args: argparse.Namespace) -> int:
    manifest, ratings = _load(args)
    _write_labels(args, manifest, ratings, args.out)
    return 0


def _add_db(p: argparse.ArgumentParser) -> None:
    p.add_argument("study_dir", metavar="STUDY_DIR", help="folder written by `study prepare`")
    p.add_argument("--db", help="ratings database (default: STUDY_DIR/study.sqlite)")


def _add_label_opts(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--kinds",
        default="recorded,generated",
        help="which clips to label: recorded, generated or both (default both)",
    )
    p.add_argument(
        "--min-ratings",
        type=int,
        default=1,
        help="leave out clips with fewer ratings than this (default 1)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    study = subparsers.add_parser("study", help="run a perceptual study of generated motion")
    study.set_defaults(func=lambda args: (study.print_help(), 1)[1])
    sub = study.add_subparsers(dest="study_command", metavar="STEP")

    p = sub.add_parser("prepare", help="render clips to videos with neutral names + manifest")
    p.add_argument(
        "--clips",
        nargs="+",
        action="append",
        metavar="DIR_OR_LIST",
        help="clip files (.bvh/.csv), folders of them, or .txt lists of paths",
    )
    p.add_argument("--out", required=True, metavar="STUDY_DIR", help="study folder to write")
    p.add_argument(
        "--labels",
        metavar="CSV",
        help="label CSV: path,valence,arousal[,source_kind]; other clips are "
        "labelled from their file names (Bandai styles, zone codes like HVLA)",
    )
    p.add_argument(
        "--kind",
        choices=SOURCE_KINDS,
        default="recorded",
        help="source kind of clips the label CSV does not classify",
    )
    p.add_argument("--format", choices=("mp4", "gif"), default="mp4", help="video format")
    p.add_argument("--fps", type=float, default=None, help="video frame rate (renderer default)")
    p.add_argument(
        "--max-seconds",
        type=float,
        default=None,
        help="cut every clip to this many seconds (same length for all clips)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed for the neutral clip ids")
    p.add_argument("--force", action="store_true", help="replace an existing study manifest")
    p.set_defaults(func=cmd_prepare)

    p = sub.add_parser("serve", help="serve the web questionnaire")
    _add_db(p)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    p.add_argument(
        "--admin-token",
        help=f"enables /api/admin/* with this bearer token ('random' makes one; "
        f"also read from ${ADMIN_ENV})",
    )
    p.add_argument(
        "--seed", type=int, default=None, help="seed for the per-participant clip orders"
    )
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("export", help="write every rating to a CSV file")
    _add_db(p)
    p.add_argument("--out", required=True, help="CSV file to write")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("analyze", help="statistics, figure and HTML report")
    _add_db(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the report")
    p.add_argument(
        "--ratings-as-labels",
        metavar="OUT_CSV",
        help="also write perceived valence/arousal per clip as a label CSV",
    )
    _add_label_opts(p)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser(
        "ratings-as-labels", help="write perceived valence/arousal per clip as a corpus label CSV"
    )
    _add_db(p)
    p.add_argument("--out", required=True, metavar="OUT_CSV", help="label CSV to write")
    _add_label_opts(p)
    p.set_defaults(func=cmd_labels)
