"""``affectmotion generate``: new walks in any affective state, transitions, keyframed schedules.

    affectmotion generate --model M --valence V --arousal A --frames N --out OUT.bvh
        [--to-valence V2] [--to-arousal A2] [--hold H] [--transition K]
        [--schedule FILE.csv] [--seed S] [--gibbs 30] [--count C]
        [--format bvh|glb|gltf|csv|npy] [--bvh-layout standard|source] [--seed-clip CLIP.bvh]
        [--context NAME=VALUE ...] [--movement TYPE] [--turn DEG_PER_S | --path PATH.csv]

Without ``--model`` the packaged pretrained model is used. ``--hold`` and ``--transition`` are
frames, or seconds with an ``s`` suffix (``2s``). ``--count C`` writes ``OUT_000.bvh`` ...
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from affectmotion.atomic import check_writable
from affectmotion.cli import common
from affectmotion.cli.argtypes import non_negative_int as _non_negative_int
from affectmotion.cli.argtypes import number as _number
from affectmotion.cli.argtypes import positive_int as _positive_int
from affectmotion.errors import ConfigError
from affectmotion.generate.sampler import DEFAULT_GUARD
from affectmotion.generate.schedule import MAX_FRAMES
from affectmotion.generate.smoothing import KINDS as SMOOTHING_KINDS


def _duration(text: str) -> tuple[float, str]:
    """``60`` (frames) or ``2s`` / ``2.5s`` (seconds)."""
    t = text.strip().lower()
    unit = "s" if t.endswith("s") else "frames"
    body = t[:-1] if unit == "s" else t
    try:
        value = float(body)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a duration: {text!r} (frames, or seconds like 2s)"
        ) from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"a duration must be >= 0, got {text}")
    if unit == "frames" and value != int(value):
        raise argparse.ArgumentTypeError(f"frames must be a whole number, got {text} (or use 2s)")
    return value, unit


#: Most clips one command writes (--count).
MAX_COUNT = 1000
#: Most Gibbs steps per frame (--gibbs; the paper uses 30).
MAX_GIBBS = 1000


def _frames(d: tuple[float, str] | None, fps: float, default: int, option: str = "") -> int:
    if d is None:
        return default
    value, unit = d
    frames = value * fps if unit == "s" else value
    if frames >= MAX_FRAMES:
        raise ConfigError(
            f"{option} {value:g}{'s' if unit == 's' else ''}: at most "
            f"{MAX_FRAMES - 1} frames ({(MAX_FRAMES - 1) / fps:.0f} s)"
        )
    return round(frames) if unit == "s" else int(frames)


def check_bounds(frames: int | None, count: int, gibbs: int) -> None:
    """ConfigError unless ``--frames`` x ``--count`` stays within :data:`MAX_FRAMES` frames in
    all, ``--count`` within :data:`MAX_COUNT` and ``--gibbs`` within :data:`MAX_GIBBS`."""
    if count > MAX_COUNT:
        raise ConfigError(f"--count {count}: at most {MAX_COUNT} clips per command")
    if gibbs > MAX_GIBBS:
        raise ConfigError(f"--gibbs {gibbs}: at most {MAX_GIBBS} Gibbs steps per frame (30 usual)")
    if frames is not None and frames * count > MAX_FRAMES:
        what = f"--frames {frames}" + (f" x --count {count}" if count > 1 else "")
        raise ConfigError(
            f"{what}: at most {MAX_FRAMES} frames in all ({MAX_FRAMES / 30 / 3600:.1f} h at 30 fps)"
        )


def _extra_context(items: list[str] | None) -> dict[str, float]:
    from affectmotion.corpus.labels import finite_number

    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--context expects NAME=VALUE, got {item!r}")
        out[name.strip()] = finite_number(value, f"--context {name}:")
    return out


def _model_path(args: argparse.Namespace) -> Path:
    return common.checkpoint_path(args.model)


def build_schedule(
    args: argparse.Namespace, names: tuple[str, ...], fps: float, implied: tuple[str, ...] = ()
) -> tuple:
    """(Schedule over the model's context names, number of frames) from the arguments; an
    ``implied`` dimension (tempo) the arguments do not give is left out of the schedule, for
    generation to take from the affect."""
    from affectmotion.generate.schedule import Schedule, read_schedule, transition

    extra = _extra_context(args.context)
    if getattr(args, "movement", None):
        from affectmotion.corpus.movement import movement_units

        extra.update(movement_units(names, args.movement, "--movement"))
    unknown = sorted(set(extra) - set(names))
    if unknown:
        raise ConfigError(
            f"--context {', '.join(unknown)}: the model's context is {', '.join(names)}"
        )
    ramp = any(
        x is not None for x in (args.to_valence, args.to_arousal, args.hold, args.transition)
    )
    if args.schedule:
        if args.valence is not None or args.arousal is not None or ramp:
            raise ConfigError(
                "--schedule replaces --valence/--arousal and --to-valence/--to-arousal/--hold/"
                "--transition: give one or the other"
            )
        from affectmotion.generate.schedule import with_movement_units

        sched = with_movement_units(read_schedule(args.schedule), names)
        n = args.frames if args.frames is not None else sched.length
        keep = [nm for nm in names if nm not in implied or nm in extra or nm in sched.names]
        return sched.select(keep, extra), n
    if args.valence is None or args.arousal is None:
        raise ConfigError("give --valence and --arousal (or --schedule FILE.csv)")
    if args.frames is None:
        raise ConfigError("give --frames N (how many frames to generate)")
    n = int(args.frames)
    base = {"valence": args.valence, "arousal": args.arousal, **extra}
    names = tuple(nm for nm in names if nm in base or nm not in implied)
    missing = [nm for nm in names if nm not in base]
    if missing:
        raise ConfigError(
            f"the model's context also has {', '.join(missing)}: give --context NAME=VALUE"
        )
    start = [float(base[nm]) for nm in names]
    if not ramp:
        return Schedule(np.array([0]), np.array([start]), names), n
    end_values = dict(base)
    if args.to_valence is not None:
        end_values["valence"] = args.to_valence
    if args.to_arousal is not None:
        end_values["arousal"] = args.to_arousal
    end = [float(end_values[nm]) for nm in names]
    hold = _frames(args.hold, fps, n // 3, "--hold")
    frames = _frames(args.transition, fps, n // 3, "--transition")
    return transition(start, end, hold, frames, names), n


def extrapolation_notice(names: tuple[str, ...], points: np.ndarray) -> str | None:
    """One line saying that valence/arousal values beyond [-1, 1] extrapolate, or None."""
    beyond = []
    for i, name in enumerate(names):
        if name in ("valence", "arousal"):
            values = points[:, i]
            far = values[np.abs(values) > 1.0]
            if far.size:
                beyond.append(f"{name} {far[np.argmax(np.abs(far))]:g}")
    if not beyond:
        return None
    return (
        f"affectmotion: note: {' and '.join(beyond)} lies beyond the recorded range [-1, 1]: "
        "the model extrapolates (an exaggerated state), which may look less natural"
    )


def _turn(args: argparse.Namespace, ckpt, n_frames: int, fps: float) -> np.ndarray | None:
    """The turn per frame of ``--turn`` or the schedule's ``turn`` column (None: no turn)."""
    from affectmotion.generate.steering import turn_per_frame

    return turn_per_frame(args.turn, args.schedule, n_frames, fps)


def _switches(ckpt, schedule, n_frames: int) -> bool:
    """True when the schedule changes a movement model's movement type (generate/switching.py)."""
    from affectmotion.generate.schedule import context_array
    from affectmotion.generate.switching import movement_changes

    if not any(n.startswith("movement:") for n in ckpt.context.names):
        return False
    return movement_changes(ckpt, context_array(ckpt, schedule, n_frames, 1)[0])


def cmd_generate(args: argparse.Namespace) -> int:
    from affectmotion.generate.export import ROTATION_FORMATS, export_generation, format_of
    from affectmotion.generate.sampler import Sampler, generate
    from affectmotion.model.checkpoint import load_checkpoint

    check_bounds(args.frames, args.count, args.gibbs)  # before anything is read or allocated
    if args.path and (args.count != 1 or args.turn is not None or args.seed_clip):
        raise ConfigError("--path steers one clip: it takes no --count, --turn or --seed-clip")
    path = _model_path(args)
    ckpt = load_checkpoint(path)
    rep = ckpt.representation
    fps = float(rep.fps_) if rep is not None else 30.0
    fmt = format_of(args.out, args.format)
    if rep is not None and rep.kind_ == "positions" and fmt in ROTATION_FORMATS:
        if fmt != "bvh" or args.format == "bvh" or Path(args.out).suffix.lower() == ".bvh":
            what = "BVH" if fmt == "bvh" else "glTF"
            raise ConfigError(
                f"--out {args.out}: {path.name} generates joint positions, not rotations, and "
                f"cannot write {what}; it writes csv (positions, with a .skel and a frame-rate "
                "sidecar) or npy (the model rows): use --out NAME.csv, or --format csv or npy"
            )
        fmt = "csv"  # OUT without a suffix: the positions' own format
    if rep is None and fmt != "npy":
        raise ConfigError(f"{path} has no representation: only --format npy is possible")
    names = tuple(ckpt.context.names)
    schedule, n_frames = build_schedule(args, names, fps, tuple(ckpt.context.implied))
    check_bounds(n_frames, args.count, args.gibbs)  # a schedule's length, too
    check_writable(args.out)  # an unwritable --out fails now, not after generating
    notice = extrapolation_notice(schedule.names, schedule.points)
    if notice:
        print(notice, file=sys.stderr)
    seed_motion = None
    if args.seed_clip:
        from affectmotion.mocap.files import read_motion

        seed_motion = read_motion(args.seed_clip)
    seed = args.seed
    if seed is None:
        seed = int(np.random.SeedSequence().entropy % (2**32))
    if args.paper:
        args.no_guard, args.smoothing, args.no_foot_ik = True, "none", True
    guard = None if args.no_guard else DEFAULT_GUARD
    sampler = Sampler.for_checkpoint(ckpt, n_gibbs=args.gibbs, guard=guard)
    if args.path:
        from affectmotion.generate.following import follow_path

        gen = follow_path(
            ckpt, schedule, n_frames, args.path, rng=seed, movement=args.movement, sampler=sampler
        )
    elif _switches(ckpt, schedule, n_frames) and not args.seed_clip:
        from affectmotion.generate.following import generate_switching

        gen = generate_switching(
            ckpt, schedule, n_frames, args.count, seed, sampler, smoothing=args.smoothing
        )
    else:
        gen = generate(
            ckpt,
            schedule,
            n_frames,
            count=args.count,
            rng=seed,
            seed_motion=seed_motion,
            sampler=sampler,
            progress=not args.quiet,
            smoothing=args.smoothing,
        )
    turn = None if args.path else _turn(args, ckpt, n_frames, fps)
    if turn is not None:
        from affectmotion.generate.steering import steer_rows

        gen.rows = np.stack([steer_rows(ckpt, r, turn) for r in gen.rows])
    if not np.all(np.isfinite(gen.rows)):
        bad = [i for i in range(gen.n_streams) if not np.all(np.isfinite(gen.rows[i]))]
        raise ConfigError(
            f"{path}: the model diverged (NaN or infinity) in clip(s) {bad}; this model is not "
            "stable for this state: try another state, fewer frames, or a better trained model"
        )
    paths = export_generation(
        ckpt, gen, args.out, fmt, layout=args.bvh_layout, feet=not args.no_foot_ik
    )
    if not args.quiet:
        zones = sorted({z for z in gen.zones if z})
        seeded = f"seeded from zone {', '.join(zones)}" if zones else "seeded from the clip"
        print(
            f"wrote {len(paths)} file(s): {paths[0]}"
            + (f" ... {paths[-1]}" if len(paths) > 1 else "")
            + f" ({n_frames} frames at {fps:g} fps, {args.gibbs} Gibbs steps, seed {seed}, "
            f"{seeded})",
            file=sys.stderr,
        )
        from affectmotion.generate.feet import contacts_path

        if not args.no_foot_ik and contacts_path(paths[0]).exists():
            print(
                f"feet planted by leg IK; contacts per frame in {contacts_path(paths[0])}"
                + (" ..." if len(paths) > 1 else "")
                + " (--no-foot-ik: the model's legs as they are)",
                file=sys.stderr,
            )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "generate",
        help="generate walks in given affective states",
        description="Generate new motion with a trained model in any affective state "
        "(valence and arousal in [-1, 1]; values beyond exaggerate), a transition from one "
        "state to another, or a keyframed schedule. Writes BVH (the training skeleton), "
        "glTF 2.0 (.glb/.gltf: that skeleton skinned and animated, in metres), position CSV "
        "or the raw model rows (NPY).",
    )
    common.add_model_option(p)
    p.add_argument("--valence", type=_number, help="valence of the (first) state")
    p.add_argument("--arousal", type=_number, help="arousal of the (first) state")
    p.add_argument("--to-valence", dest="to_valence", type=_number, help="valence to ramp to")
    p.add_argument("--to-arousal", dest="to_arousal", type=_number, help="arousal to ramp to")
    p.add_argument(
        "--hold",
        type=_duration,
        help="frames (or seconds, e.g. 2s) in the first state before the ramp "
        "(default: a third of --frames)",
    )
    p.add_argument(
        "--transition",
        type=_duration,
        help="length of the ramp in frames (or seconds, e.g. 1s; 0 cuts; default: a third)",
    )
    p.add_argument(
        "--schedule",
        metavar="FILE.csv",
        help="keyframes: CSV with header frame,valence,arousal[,extra...]",
    )
    p.add_argument(
        "--context",
        nargs="+",
        metavar="NAME=VALUE",
        help="constant values of extra context dimensions the model has",
    )
    p.add_argument(
        "--movement",
        metavar="TYPE",
        help="movement type of a model with a movement context (bandai-locomotion: walk, "
        "walk-back, walk-left, walk-right, run, dash; default walk; a schedule's movement "
        "column overrides it)",
    )
    p.add_argument(
        "--turn",
        type=_number,
        metavar="DEG_PER_S",
        help="turn the path and heading by this many degrees per second (+ left) beyond what "
        "the model does (a schedule's turn column gives it per keyframe)",
    )
    p.add_argument(
        "--path",
        metavar="PATH.csv",
        help="follow a path of x,z waypoints (CSV with header x,z, in the model's units: cm "
        "for Bandai) from the origin, turning towards it, in the movement of --movement or "
        "the schedule (one clip, live agent smoothing; ends at the path's end or after "
        "--frames)",
    )
    p.add_argument(
        "--frames",
        type=_positive_int,
        help="frames to generate per clip (default with --schedule: up to its last keyframe)",
    )
    p.add_argument("--out", required=True, metavar="OUT", help="output file (OUT.bvh)")
    p.add_argument("--count", type=_positive_int, default=1, help="clips: OUT_000, OUT_001...")
    p.add_argument(
        "--format",
        choices=["bvh", "glb", "gltf", "csv", "npy"],
        help="default: from OUT's suffix (.glb / .gltf: glTF 2.0, a skinned skeleton in metres)",
    )
    p.add_argument(
        "--bvh-layout",
        dest="bvh_layout",
        choices=["standard", "source"],
        default="standard",
        help="BVH (and glTF) channels: standard (translation on the root only, plays the same "
        "in Blender, three.js and game engines; default) or source (the training files' "
        "channels, e.g. Bandai's six on every joint, for a round trip into that pipeline)",
    )
    p.add_argument("--seed", type=_non_negative_int, help="random seed (printed when omitted)")
    p.add_argument("--gibbs", type=_non_negative_int, default=30, help="Gibbs steps per frame (30)")
    p.add_argument(
        "--seed-clip",
        dest="seed_clip",
        metavar="CLIP",
        help="start from the end of this clip (BVH, or position CSV) instead of a seed window",
    )
    p.add_argument(
        "--no-guard",
        action="store_true",
        help="the paper's procedure exactly: do not clip frames to the training rows' range "
        f"(default: clip to it widened by {round(DEFAULT_GUARD * 100)}%% of it on each side)",
    )
    p.add_argument(
        "--smoothing",
        choices=SMOOTHING_KINDS,
        default="zero-phase",
        help="output low-pass: zero-phase (default, 7 Hz Butterworth run both ways, no delay), "
        "causal (5.5 Hz, what a live agent shows) or none (the model's frames as they are)",
    )
    p.add_argument(
        "--paper",
        action="store_true",
        help="the paper's procedure exactly: --smoothing none, --no-guard and --no-foot-ik",
    )
    p.add_argument(
        "--no-foot-ik",
        dest="no_foot_ik",
        action="store_true",
        help="keep the model's legs as they are (default: feet in contact with the floor are "
        "planted by two-bone leg IK and each clip's contacts are written to OUT.contacts.csv: "
        "frame,left,right,left_ankle,left_toe,right_ankle,right_toe, 1 = in contact)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=cmd_generate)
