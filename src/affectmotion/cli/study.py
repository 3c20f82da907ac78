"""``affectmotion study``: prepare, serve, export and analyze a perceptual study."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

from affectmotion.apps.study.manifest import SOURCE_KINDS, load_manifest
from affectmotion.cli.common import (
    Subparsers,
    add_command,
    add_out_option,
    add_seed_option,
    options,
)
from affectmotion.errors import ConfigError

if TYPE_CHECKING:
    from affectmotion.apps.study.manifest import StudyManifest
    from affectmotion.apps.study.storage import RatingRecord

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
    import numpy as np

    from affectmotion.apps.study.labels import read_label_csv
    from affectmotion.apps.study.prepare import (
        collect_clip_paths,
        prepare_study,
        study_clip_paths,
        with_kinds,
    )

    labels = read_label_csv(args.labels) if args.labels else None
    exclude = [args.labels] if args.labels else []
    paths: list[Path] = []
    for kind in SOURCE_KINDS:
        groups = getattr(args, kind) or []
        if groups:
            given = collect_clip_paths([s for g in groups for s in g], exclude=exclude)
            labels = with_kinds(labels, given, kind, f"--{kind}")
            paths += given
    specs = [s for group in (args.clips or []) for s in group]
    if specs or not paths:
        paths += study_clip_paths(specs, labels, args.labels)
    paths = list(dict.fromkeys(p.resolve() for p in paths))
    rng = np.random.default_rng(args.seed)
    manifest = prepare_study(
        paths,
        args.out,
        rng=rng,
        labels=labels,
        default_kind=args.kind,
        video_format=args.format,
        **options(args, "fps", "max_seconds", "force"),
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
        admin_token=token,
        **options(args, "host", "port", "seed", "sessions_per_minute"),
    )
    return 0


def _load(args: argparse.Namespace) -> tuple[StudyManifest, list[RatingRecord]]:
    from affectmotion.apps.study.storage import read_ratings

    return load_manifest(args.study_dir), read_ratings(_db(args))


def cmd_export(args: argparse.Namespace) -> int:
    from affectmotion.apps.study.report import write_ratings_csv

    manifest, ratings = _load(args)
    write_ratings_csv(args.out, manifest, ratings)
    print(f"wrote {len(ratings)} ratings to {args.out}")
    return 0


def _write_labels(
    args: argparse.Namespace, manifest: StudyManifest, ratings: list[RatingRecord], out: str
) -> None:
    from affectmotion.apps.study.report import write_ratings_as_labels

    path, n = write_ratings_as_labels(
        out, manifest, ratings, kinds=_kinds(args.kinds), min_ratings=args.min_ratings
    )
    print(f"wrote perceived valence/arousal of {n} clips to {path}")
    print(
        "  (a manifest naming the clips where they lie: train on it with "
        f"`affectmotion train --corpus {path} --allow-outside-paths`)"
    )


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


def _register_prepare(sub: Subparsers) -> None:
    help_ = "render clips to videos with neutral names + manifest"
    p = add_command(sub, "prepare", cmd_prepare, help=help_)
    p.add_argument(
        "--clips",
        nargs="+",
        action="append",
        metavar="DIR_OR_LIST",
        help="clip files (.bvh/.csv), folders of them, or .txt lists of paths, whose source "
        "kind comes from --labels or --kind (a clip inside the data root is recorded)",
    )
    for kind, what in (("recorded", "recordings"), ("generated", "clips a model generated")):
        p.add_argument(
            f"--{kind}",
            nargs="+",
            action="append",
            metavar="DIR_OR_LIST",
            help=f"{what}: files, folders or .txt lists, as --clips",
        )
    add_out_option(p, "study folder to write", metavar="STUDY_DIR")
    p.add_argument(
        "--labels",
        metavar="CSV",
        help="label CSV: path,valence,arousal[,source_kind]; other clips are labelled from "
        "their file names (Bandai styles, zone codes like HVLA)",
    )
    p.add_argument(
        "--kind",
        choices=SOURCE_KINDS,
        default=None,
        help="source kind of the --clips the label CSV does not classify (no default: a clip "
        "whose kind nothing gives is refused, unless it lies inside the data root)",
    )
    p.add_argument("--format", choices=("mp4", "gif"), default="mp4", help="video format")
    p.add_argument("--fps", type=float, default=None, help="video frame rate (renderer default)")
    p.add_argument(
        "--max-seconds",
        type=float,
        default=None,
        help="cut every clip to this many seconds (same length for all clips)",
    )
    add_seed_option(p, None, "seed for the neutral clip ids")
    p.add_argument("--force", action="store_true", help="replace an existing study manifest")


def _register_serve(sub: Subparsers) -> None:
    p = add_command(sub, "serve", cmd_serve, help="serve the web questionnaire")
    _add_db(p)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    p.add_argument(
        "--admin-token",
        help=f"enables /api/admin/* with this bearer token ('random' makes one; also read "
        f"from ${ADMIN_ENV})",
    )
    add_seed_option(p, None, "seed for the per-participant clip orders")
    p.add_argument(
        "--sessions-per-minute",
        type=int,
        default=60,
        metavar="N",
        help="new participant sessions one address may open per minute (default 60; 0: no "
        "limit; behind a reverse proxy all share its address)",
    )


def register(subparsers: Subparsers) -> None:
    study = subparsers.add_parser("study", help="run a perceptual study of generated motion")
    study.set_defaults(func=lambda args: (study.print_help(), 1)[1])
    sub = study.add_subparsers(dest="study_command", metavar="STEP")
    _register_prepare(sub)
    _register_serve(sub)

    p = add_command(sub, "export", cmd_export, help="write every rating to a CSV file")
    _add_db(p)
    add_out_option(p, "CSV file to write", metavar="CSV")

    p = add_command(sub, "analyze", cmd_analyze, help="statistics, figure and HTML report")
    _add_db(p)
    add_out_option(p, "folder for the report", metavar="DIR")
    p.add_argument(
        "--ratings-as-labels",
        metavar="OUT_CSV",
        help="also write perceived valence/arousal per clip as a label CSV",
    )
    _add_label_opts(p)

    help_ = "write perceived valence/arousal per clip as a corpus label CSV"
    p = add_command(sub, "ratings-as-labels", cmd_labels, help=help_)
    _add_db(p)
    add_out_option(p, "label CSV to write", metavar="OUT_CSV")
    _add_label_opts(p)
