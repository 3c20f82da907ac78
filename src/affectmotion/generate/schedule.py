"""Affect over time: what context the generator reads at every frame.

A :class:`Schedule` is a piecewise-linear curve through keyframes ``(frame, values)``: before the
first keyframe and after the last the values are held. Every schedule the toolkit makes is one:

- :func:`constant`: one state for every frame;
- :func:`transition`: hold one state for ``hold`` frames, then ramp linearly to another over
  ``frames`` frames, then hold the new state;
- :func:`movement_cuts`: one state, the movement type cut from one to the next at keyframes;
- :func:`keyframes` / :func:`read_schedule`: any keyframes, the latter from a CSV file
  ``frame,valence,arousal[,extra...]``; a ``movement`` column names a movement type per keyframe
  (``walk``, ``run``, ...), read as the one-hot ``movement:<type>`` columns
  (:mod:`affectmotion.corpus.movement`), so a clip blends from one movement to the next.

Values are the public ones (valence and arousal in [-1, 1], the study's scale); values outside
that range are allowed (extrapolation, "exaggeration"). ``schedule.values(n)`` gives the
``(n, L)`` float32 array the sampler reads, one row per generated frame; :func:`context_array`
matches a schedule (or an array) to a checkpoint's context dimensions.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affectmotion.atomic import atomic_write_text
from affectmotion.corpus.labels import finite_number
from affectmotion.corpus.movement import MOVEMENT, PREFIX, check_movement, movement_types, unit_name
from affectmotion.errors import ConfigError
from affectmotion.model.checkpoint import Checkpoint

DEFAULT_NAMES = ("valence", "arousal")
#: Most frames a schedule may span (keyframes at frames 0 .. MAX_FRAMES - 1): 9 h 15 min at
#: 30 fps. A keyframe beyond would only make the generator allocate for a clip nobody can use.
MAX_FRAMES = 1_000_000


@dataclass(frozen=True)
class Schedule:
    """Keyframes ``frames`` (K,) strictly increasing ints >= 0 and ``points`` (K, L) public
    values, linearly interpolated in between and held outside; ``names`` the L dimensions."""

    frames: np.ndarray
    points: np.ndarray
    names: tuple[str, ...] = DEFAULT_NAMES

    def __post_init__(self) -> None:
        frames = np.asarray(self.frames, dtype=np.int64).reshape(-1)
        points = np.asarray(self.points, dtype=np.float64)
        if points.ndim == 1:
            points = points[None, :]
        names = tuple(str(n) for n in self.names)
        if len(frames) == 0:
            raise ConfigError("a schedule needs at least one keyframe")
        if points.shape != (len(frames), len(names)):
            raise ConfigError(
                f"schedule: {len(frames)} keyframes need points of shape "
                f"({len(frames)}, {len(names)}) for {', '.join(names)}, got {points.shape}"
            )
        if frames[0] < 0 or np.any(np.diff(frames) <= 0):
            raise ConfigError(
                f"schedule keyframes must be increasing frame numbers >= 0, got {frames.tolist()}"
            )
        if frames[-1] >= MAX_FRAMES:
            raise ConfigError(
                f"schedule keyframe at frame {int(frames[-1])}: keyframes must be below frame "
                f"{MAX_FRAMES} ({MAX_FRAMES} frames at most)"
            )
        if not np.all(np.isfinite(points)):
            raise ConfigError("schedule values must be finite numbers")
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "names", names)

    @property
    def n_dims(self) -> int:
        return len(self.names)

    @property
    def length(self) -> int:
        """Frames up to and including the last keyframe (the natural length of the schedule)."""
        return int(self.frames[-1]) + 1

    def at(self, frame: float | np.ndarray) -> np.ndarray:
        """Values at ``frame`` (scalar -> (L,), array (T,) -> (T, L)), float32."""
        t = np.asarray(frame, dtype=np.float64)
        out = np.stack(
            [np.interp(t, self.frames, self.points[:, j]) for j in range(self.n_dims)], axis=-1
        )
        return out.astype(np.float32)

    def values(self, n_frames: int | None = None) -> np.ndarray:
        """The ``(n_frames, L)`` float32 context of frames ``0 .. n_frames - 1``
        (default: :attr:`length`)."""
        n = self.length if n_frames is None else int(n_frames)
        if n < 0:
            raise ConfigError(f"a schedule cannot be read for {n} frames")
        return self.at(np.arange(n))

    def select(self, names: Sequence[str], defaults: dict[str, float] | None = None) -> Schedule:
        """The same schedule over ``names`` (a model's context dimensions, in its order):
        missing dimensions take a constant from ``defaults`` or raise ConfigError."""
        defaults = dict(defaults or {})
        cols = []
        for n in names:
            if n in self.names:
                cols.append(self.points[:, self.names.index(n)])
            elif n in defaults:
                cols.append(np.full(len(self.frames), float(defaults[n])))
            else:
                raise ConfigError(
                    f"the schedule has no values for the context dimension {n!r} "
                    f"(it has {', '.join(self.names)})"
                )
        return Schedule(self.frames, np.stack(cols, axis=1), tuple(names))

    def to_csv(self) -> str:
        """CSV text ``frame,<names...>`` that :func:`read_schedule` reads back."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["frame", *self.names])
        for f, row in zip(self.frames, self.points, strict=True):
            w.writerow([int(f), *(f"{x:.9g}" for x in row)])
        return buf.getvalue()

    def write(self, path: str | Path) -> Path:
        """Write :meth:`to_csv` to ``path`` atomically."""
        atomic_write_text(path, self.to_csv())
        return Path(path)


def _state(values: Sequence[float] | float, names: Sequence[str]) -> np.ndarray:
    v = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if v.shape != (len(names),):
        raise ConfigError(
            f"a state needs {len(names)} values ({', '.join(names)}), got {v.tolist()}"
        )
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"state values must be finite numbers, got {v.tolist()}")
    return v


def constant(
    valence: float, arousal: float, *extra: float, names: Sequence[str] = DEFAULT_NAMES
) -> Schedule:
    """The same state at every frame."""
    names = tuple(names)
    return Schedule(np.array([0]), _state([valence, arousal, *extra], names)[None], names)


def transition(
    start: Sequence[float],
    end: Sequence[float],
    hold: int,
    frames: int,
    names: Sequence[str] = DEFAULT_NAMES,
) -> Schedule:
    """Hold ``start`` for the first ``hold`` frames, then ramp linearly to ``end`` over the next
    ``frames`` frames (each moves ``(end - start) / frames``; the last of them, frame
    ``hold + frames - 1``, is at ``end``), then hold ``end``. ``frames=0`` is a cut: frame
    ``hold`` is already at ``end``."""
    names = tuple(names)
    a, b = _state(start, names), _state(end, names)
    hold, frames = int(hold), int(frames)
    if hold < 0 or frames < 0:
        raise ConfigError(f"hold and transition must be >= 0 frames, got {hold} and {frames}")
    if frames == 0:
        keys = [(hold - 1, a), (hold, b)]
    else:
        keys = [(hold - 1, a), (hold + frames - 1, b)]
        if hold == 0:  # the ramp starts at once: frame 0 has already moved one step
            keys = [(0, a + (b - a) / frames), (frames - 1, b)]
    if hold > 1:
        keys.insert(0, (0, a))
    keys = [(f, v) for f, v in keys if f >= 0]
    dedup = {f: v for f, v in keys}
    return Schedule(np.array(sorted(dedup)), np.stack([dedup[f] for f in sorted(dedup)]), names)


def keyframes(
    frames: Sequence[int], points: Sequence[Sequence[float]], names: Sequence[str] = DEFAULT_NAMES
) -> Schedule:
    """Piecewise-linear through ``(frames[k], points[k])``."""
    return Schedule(np.asarray(frames), np.asarray(points, dtype=np.float64), tuple(names))


def movement_cuts(
    checkpoint: Checkpoint, valence: float, arousal: float, keys: Sequence[tuple[int, str]]
) -> Schedule:
    """One state in movement types cut at the keyframes ``keys`` [(frame, type), ...] of a
    checkpoint with a movement context: each type held up to the frame before the next."""
    types = movement_types(checkpoint.context)
    names = ("valence", "arousal", *(unit_name(m) for m in types))
    frames: list[int] = []
    points: list[list[float]] = []
    for k, (frame, m) in enumerate(keys):
        if k:  # a cut: the previous type held up to the frame before
            frames.append(frame - 1)
            points.append(points[-1])
        frames.append(frame)
        points.append([valence, arousal, *(float(m == t) for t in types)])
    return Schedule(np.array(frames), np.array(points), names)


def read_schedule(path: str | Path) -> Schedule:
    """Read keyframes from a CSV with a header ``frame,valence,arousal[,extra...]``.

    One row per keyframe: an integer frame number (increasing) and a number for every other
    column but ``movement``, which names a movement type (one-hot ``movement:<type>`` columns
    over the types the file names); blank lines and lines starting with ``#`` are skipped.
    Errors name the file and line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the schedule ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: the schedule is not a UTF-8 text file") from None
    header: list[str] | None = None
    frames: list[int] = []
    points: list[list[float]] = []
    moves: list[str] = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in next(csv.reader([line]))]
        if header is None:
            header = [c.lower() for c in cells]
            if len(header) < 3 or header[:3] != ["frame", "valence", "arousal"]:
                raise ConfigError(
                    f"{path}:{line_no}: the header must start with frame,valence,arousal "
                    f"(got {','.join(cells)})"
                )
            if any(not c for c in header) or len(set(header)) != len(header):
                raise ConfigError(f"{path}:{line_no}: empty or repeated column names in header")
            continue
        if len(cells) != len(header):
            raise ConfigError(
                f"{path}:{line_no}: {len(cells)} values, expected {len(header)} "
                f"({','.join(header)})"
            )
        try:
            f = float(cells[0])
        except ValueError:
            raise ConfigError(f"{path}:{line_no}: frame {cells[0]!r} is not a number") from None
        if not math.isfinite(f) or f != int(f) or f < 0:
            raise ConfigError(f"{path}:{line_no}: frame {cells[0]!r} must be a whole number >= 0")
        if f >= MAX_FRAMES:
            raise ConfigError(
                f"{path}:{line_no}: frame {cells[0]} is too far: keyframes must be below frame "
                f"{MAX_FRAMES} ({MAX_FRAMES} frames at most)"
            )
        if frames and int(f) <= frames[-1]:
            raise ConfigError(
                f"{path}:{line_no}: frame {int(f)} does not come after frame {frames[-1]}"
            )
        row = []
        for name, c in zip(header[1:], cells[1:], strict=True):
            if name == MOVEMENT:
                if not c or c[0].isdigit() or c[0] in "+-.":
                    raise ConfigError(
                        f"{path}:{line_no}: movement {c!r} must name a movement type "
                        "(walk, run, walk-left, ...)"
                    )
                moves.append(c.lower())
                continue
            row.append(finite_number(c, f"{path}:{line_no}: {name}"))
        frames.append(int(f))
        points.append(row)
    if header is None:
        raise ConfigError(f"{path}: empty schedule (expected a header frame,valence,arousal)")
    if not frames:
        raise ConfigError(f"{path}: the schedule has a header but no keyframes")
    names = [n for n in header[1:] if n != MOVEMENT]
    values = np.array(points, dtype=np.float64).reshape(len(frames), len(names))
    if moves:
        types = sorted(set(moves))
        one_hot = np.array([[float(m == t) for t in types] for m in moves])
        names += [unit_name(t) for t in types]
        values = np.concatenate([values, one_hot], axis=1)
    return Schedule(np.array(frames), values, tuple(names))


def with_movement_units(schedule: Schedule, names: Sequence[str]) -> Schedule:
    """``schedule`` with the movement units of a model's context ``names`` it leaves out at 0,
    where it gives any movement unit (so naming ``run`` is not also the default ``walk``);
    ConfigError, naming the choices, for a movement type the model has none for."""
    own = movement_types(schedule.names)
    if not own:
        return schedule
    for m in own:
        check_movement(names, m, "schedule movement")
    missing = [n for n in names if n.startswith(PREFIX) and n not in schedule.names]
    if not missing:
        return schedule
    zeros = np.zeros((len(schedule.frames), len(missing)))
    points = np.concatenate([schedule.points, zeros], axis=1)
    return Schedule(schedule.frames, points, (*schedule.names, *missing))


def context_array(
    checkpoint: Checkpoint, schedule: Schedule | np.ndarray, n_frames: int | None, count: int
) -> np.ndarray:
    """Public context ``(count, T, L)`` from a Schedule (matched to the checkpoint's context
    names) or an array ``(T, L)`` / ``(count, T, L)``. Implied dimensions (tempo) the schedule
    leaves out, or all of them in an array of the other dimensions only, come from their
    tables."""
    coding = checkpoint.context
    names = tuple(coding.names)
    if isinstance(schedule, Schedule):
        schedule = with_movement_units(schedule, names)
        given = [n for n in names if n in schedule.names or n not in coding.implied]
        values = coding.complete(schedule.select(given).values(n_frames), given)
    else:
        values = np.asarray(schedule, dtype=np.float32)
        if n_frames is not None and values.shape[-2:-1] != (n_frames,):
            raise ConfigError(f"context array has {values.shape[-2]} frames, asked for {n_frames}")
        if coding.implied and values.shape[-1:] == (len(coding.commanded),):
            values = coding.complete(values, coding.commanded)
    if values.shape[-1:] != (len(names),):
        raise ConfigError(
            f"the context needs {len(names)} values per frame ({', '.join(names)}), "
            f"got shape {values.shape}"
        )
    if values.ndim == 2:
        values = np.broadcast_to(values[None], (count, *values.shape))
    if values.ndim != 3 or values.shape[0] != count:
        raise ConfigError(f"context must be (T, L) or ({count}, T, L), got {values.shape}")
    if values.shape[1] < 1:
        raise ConfigError("nothing to generate: the schedule has 0 frames")
    if not np.all(np.isfinite(values)):
        raise ConfigError("the context contains NaN or infinity")
    return np.ascontiguousarray(values, dtype=np.float32)
