"""``affectmotion data``: check motion files, list a corpus, round-trip a file through the
representation.

- ``data check PATH...`` reads BVH files, position CSVs and ``.skel`` files (folders are searched
  for them) and prints frames, fps, joints, channels and duration; every bad file gives one line
  on stderr and the exit status is 2.
- ``data corpus NAME --data DIR`` lists a built-in corpus (or a manifest) with its labels and the
  frames per affect zone.
- ``data roundtrip IN --out OUT [--fps F] [--convention source|standard]`` fits the
  representation on one file, transforms and inverts it, writes the result (in IN's channel
  layout, or the standard one: translation on the root only; OUT ``.glb`` / ``.gltf``: as glTF
  2.0) and prints how far the joints moved and how many dimensions the model's input keeps.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from affectmotion.cli.common import add_manifest_options
from affectmotion.errors import AffectMotionError, ConfigError, MocapFormatError
from affectmotion.mocap.skeleton import MAX_FPS  # above it a resampling target is a typo

if TYPE_CHECKING:
    from affectmotion.mocap.positions import PointMotion
    from affectmotion.mocap.skeleton import Motion
    from affectmotion.representation import Representation

# -- helpers -----------------------------------------------------------------------------------


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or not 0 < value <= MAX_FPS:
        raise argparse.ArgumentTypeError(f"fps must be in (0, {MAX_FPS:g}], got {text}")
    return value


def _expand(paths: Sequence[str]) -> list[Path]:
    """Files named directly, plus the motion files found (recursively) in named folders."""
    from affectmotion.mocap.files import MOTION_SUFFIXES

    wanted = (*MOTION_SUFFIXES, ".skel")
    out: list[Path] = []
    for text in paths:
        p = Path(text)
        if p.is_dir():
            found = sorted(f for f in p.rglob("*") if f.suffix.lower() in wanted)
            if not found:
                raise ConfigError(f"{p}: no .bvh, .csv or .skel files in this folder")
            out += found
        else:
            out.append(p)
    return out


def _summarise(path: Path, args: argparse.Namespace) -> list[str]:
    """One table row for a good file; raises the reader's error for a bad one."""
    from affectmotion.mocap.files import read_motion
    from affectmotion.mocap.positions import read_point_skeleton, read_sidecar

    if path.suffix.lower() == ".skel":
        sk = read_point_skeleton(path)
        n_roots = int((sk.parents < 0).sum())
        return [str(path), "skel", "-", "-", str(len(sk.names)), "-", "-", f"{n_roots} root"]
    m = read_motion(path, args.skel, args.csv_fps)
    if path.suffix.lower() == ".csv":
        kind, joints, channels = "csv", len(m.names), 3 * len(m.names)
        fps = f"{m.fps:g}" if read_sidecar(path) is not None else f"{m.fps:g}*"
    else:
        kind, joints, channels = "bvh", m.skeleton.n_joints, m.skeleton.n_channels
        fps = f"{m.fps:g}"
    return [
        str(path),
        kind,
        str(m.n_frames),
        fps,
        str(joints),
        str(channels),
        f"{m.duration:.2f}",
        "",
    ]


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    right = {
        i
        for i, h in enumerate(header)
        if h in {"frames", "fps", "joints", "channels", "duration_s", "valence", "arousal"}
    }

    def fmt(r: list[str]) -> str:
        cells = [
            c.rjust(w) if i in right else c.ljust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        return "  ".join(cells).rstrip()

    return "\n".join(fmt(r) for r in [header, *rows])


# -- data check --------------------------------------------------------------------------------


def cmd_check(args: argparse.Namespace) -> int:
    files = _expand(args.paths)
    rows: list[list[str]] = []
    bad = 0
    for path in tqdm(files, "checking", disable=None if len(files) > 1 else True, leave=False):
        try:
            rows.append(_summarise(path, args))
        except AffectMotionError as exc:
            bad += 1
            msg = str(exc)
            if not isinstance(exc, MocapFormatError) and str(path) not in msg:
                msg = f"{path}: {msg}"
            print(f"affectmotion: error: {msg}", file=sys.stderr)
    if rows:
        header = ["file", "kind", "frames", "fps", "joints", "channels", "duration_s", "note"]
        print(_table(header, rows))
        if any(r[3].endswith("*") for r in rows):
            print(
                "* a position CSV without a sidecar (.csv.json) states no frame rate; assumed "
                "(set with --fps)"
            )
    print(f"{len(rows)} ok, {bad} bad", file=sys.stdout)
    return 2 if bad else 0


# -- data corpus -------------------------------------------------------------------------------


def _label_text(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def cmd_corpus(args: argparse.Namespace) -> int:
    from affectmotion.affect import ZONES
    from affectmotion.corpus import load_corpus

    rules = {"allow_outside": args.allow_outside, "allow_duplicates": args.allow_duplicates}
    clips = load_corpus(args.name, data_root=args.data, fps=args.fps, progress=True, **rules)
    extra = sorted({k for c in clips for k in c.labels if k not in ("valence", "arousal")})
    header = ["clip", "zone", "valence", "arousal", *extra, "group", "frames", "fps"]
    rows = []
    for c in clips:
        rows.append(
            [c.name, c.zone or "-", _label_text(c.valence), _label_text(c.arousal)]
            + [_label_text(c.labels.get(k)) for k in extra]
            + [c.group, str(c.n_frames), f"{c.motion.fps:g}"]
        )
    print(_table(header, rows))
    print()
    per_zone: dict[str, list[int]] = {}
    for c in clips:
        per_zone.setdefault(c.zone or "unlabelled", []).append(c.n_frames)
    order = [z for z in ZONES if z in per_zone] + (
        ["unlabelled"] if "unlabelled" in per_zone else []
    )
    zone_rows = [[z, str(len(per_zone[z])), str(sum(per_zone[z]))] for z in order]
    total = sum(c.n_frames for c in clips)
    zone_rows.append(["total", str(len(clips)), str(total)])
    print(_table(["zone", "clips", "frames"], zone_rows))
    return 0


# -- data roundtrip ----------------------------------------------------------------------------


def roundtrip(
    motion: Motion | PointMotion, fps: float | None = None
) -> tuple[Representation, Motion | PointMotion, Motion | PointMotion]:
    """Resample (optionally), fit a representation on this motion alone, transform and invert.

    Returns ``(representation, motion_at_fps, restored)``; the restored motion starts where the
    original does and uses its skeleton.
    """
    from affectmotion.mocap.positions import PointMotion
    from affectmotion.mocap.resample import resample
    from affectmotion.representation import Representation

    if fps is not None:
        motion = resample(motion, fps)
    rep = Representation().fit([motion])
    rows = rep.transform(motion)
    if isinstance(motion, PointMotion):
        restored = rep.inverse_transform(rows, start=rep.root_start(motion), name=motion.name)
    else:
        restored = rep.inverse_transform(
            rows, start=rep.root_start(motion), skeleton=motion.skeleton, name=motion.name
        )
    return rep, motion, restored


def _skel_for(src: Path, skel: str | None) -> Path | None:
    """The skeleton file a position CSV was read with (so OUT can be read back anywhere)."""
    if skel or src.suffix.lower() != ".csv":
        return None
    found = sorted(src.parent.glob("*.skel"))
    return found[0] if len(found) == 1 else None


def _positions(m: Motion | PointMotion) -> np.ndarray:
    from affectmotion.mocap.positions import PointMotion

    return m.positions if isinstance(m, PointMotion) else m.positions(include_end_sites=True)


def cmd_roundtrip(args: argparse.Namespace) -> int:
    from affectmotion.mocap.bvh import write_bvh
    from affectmotion.mocap.files import read_motion
    from affectmotion.mocap.gltf import SUFFIXES as GLTF_SUFFIXES
    from affectmotion.mocap.positions import PointMotion, write_position_csv

    src, out = Path(args.input), Path(args.out)
    want = ".csv" if src.suffix.lower() == ".csv" else ".bvh"
    gltf = want == ".bvh" and out.suffix.lower() in GLTF_SUFFIXES
    if out.suffix.lower() != want and not gltf:
        also = " (or glTF: .glb, .gltf)" if want == ".bvh" else ""
        raise ConfigError(f"--out {out}: a {src.suffix or 'BVH'} input is written as {want}{also}")
    if out.resolve() == src.resolve():
        raise ConfigError(f"--out {out}: would overwrite the input")
    motion = read_motion(src, args.skel, args.csv_fps)
    if motion.n_frames < 2:
        raise ConfigError(f"{src}: needs at least 2 frames, has {motion.n_frames}")
    try:
        rep, original, restored = roundtrip(motion, args.fps)
    except ConfigError as exc:  # a motion the representation cannot take: say which file
        raise ConfigError(f"{src}: {exc}") from None
    if isinstance(restored, PointMotion):
        write_position_csv(out, restored)
    elif gltf:  # no glTF reader: measure the motion the file animates (before float32)
        from affectmotion.mocap.gltf import gltf_motion, write_gltf

        write_gltf(out, restored, layout=args.convention)
        restored, original = (gltf_motion(m, args.convention) for m in (restored, original))
    else:
        from affectmotion.mocap.convention import apply_layout

        write_bvh(out, apply_layout(restored, args.convention))
        # the standard layout re-places the root under the hips: compare like with like
        original = apply_layout(original, args.convention)
    # measure what was written, as a user reading OUT back would see it
    written = (
        restored if gltf else read_motion(out, args.skel or _skel_for(src, args.skel), original.fps)
    )
    err = np.linalg.norm(_positions(written) - _positions(original), axis=-1)
    print(f"input:      {src} ({original.n_frames} frames at {original.fps:g} fps)")
    print(f"output:     {out}")
    print(f"dimensions: {rep.n_dims_} kept of {len(rep.all_names_)} ({rep.kind_})")
    print(f"position error (file units): max {err.max():.6g}, mean {err.mean():.6g}")
    return 0


# -- registration ------------------------------------------------------------------------------


def _add_reader_options(p: argparse.ArgumentParser, fps_flag: bool = False) -> None:
    """``--skel`` and ``--csv-fps`` (also spelled ``--fps`` where ``fps_flag``) for position
    CSVs without a sidecar."""
    p.add_argument(
        "--skel",
        metavar="FILE",
        help="bone graph for position CSVs (default: the sidecar's, else the .skel beside)",
    )
    p.add_argument(
        *(["--csv-fps", "--fps"] if fps_flag else ["--csv-fps"]),
        dest="csv_fps",
        type=_fps,
        default=None,
        metavar="F",
        help="frame rate of position CSVs without a sidecar (.csv.json), which state none "
        "(default 120; a sidecar's rate wins)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    data = subparsers.add_parser(
        "data",
        help="check motion files, list corpora, round-trip a file",
        description="Inspect motion capture files and corpora.",
    )
    sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    data.set_defaults(func=lambda _args: (data.print_help(), 1)[1])

    check = sub.add_parser(
        "check",
        help="validate BVH / position CSV / .skel files and summarise them",
        description="Read each file (folders are searched for .bvh, .csv, .skel) and print "
        "frames, fps, joints, channels and duration. Each bad file gives one error line on "
        "stderr naming the file and line; the exit status is then 2.",
    )
    check.add_argument("paths", nargs="+", metavar="PATH", help="files or folders")
    _add_reader_options(check, fps_flag=True)
    check.set_defaults(func=cmd_check)

    corpus = sub.add_parser(
        "corpus",
        help="list a corpus's clips, labels and frames per zone",
        description="List the clips of a built-in corpus (bandai-walk, bandai-all, moda-bvh, "
        "moda-positions) or of a CSV manifest (path,valence,arousal[,extra...]), with their "
        "labels and the total frames per valence/arousal zone.",
    )
    corpus.add_argument("name", metavar="NAME", help="corpus name or manifest .csv")
    corpus.add_argument(
        "--data",
        metavar="DIR",
        default=None,
        help="data root (default: $AFFECTMOTION_DATA or ../shared/data)",
    )
    corpus.add_argument(
        "--fps", type=_fps, default=30.0, help="resample clips to this rate (default 30)"
    )
    add_manifest_options(corpus)
    corpus.set_defaults(func=cmd_corpus)

    rt = sub.add_parser(
        "roundtrip",
        help="pass a file through the representation and back",
        description="Fit the motion representation on IN alone, transform it to model rows and "
        "back, write OUT (same format as IN) and print the max/mean joint position error and "
        "the number of kept dimensions.",
    )
    rt.add_argument("input", metavar="IN", help="a .bvh file or position .csv")
    rt.add_argument(
        "--out", required=True, metavar="OUT", help="output file (.bvh, .glb / .gltf, or .csv)"
    )
    rt.add_argument("--fps", type=_fps, default=None, help="resample to this rate first")
    rt.add_argument(
        "--convention",
        choices=["source", "standard"],
        default="source",
        help="BVH (or glTF) channels of OUT: source (IN's, default) or standard (translation "
        "on the root only, as `generate` writes: plays the same in Blender and three.js)",
    )
    _add_reader_options(rt)
    rt.set_defaults(func=cmd_roundtrip)
