"""Where a generation starts: a seed window from the checkpoint's zone nearest the requested
state, or the last N frames of a seed clip (and where that clip ends on the ground)."""

from __future__ import annotations

import numpy as np

from affectmotion.corpus.movement import movement_types, unit_name
from affectmotion.errors import CheckpointError, ConfigError
from affectmotion.mocap.convention import on_skeleton
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.resample import resample
from affectmotion.mocap.skeleton import Motion
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.representation.root import RootStart


def nearest_zone(checkpoint: Checkpoint, values: np.ndarray) -> str:
    """The checkpoint's seed zone whose windows' mean context is nearest to ``values`` (L,)."""
    if not checkpoint.seeds:
        raise ConfigError("the checkpoint has no seed windows: pass a seed clip")
    values = np.asarray(values, dtype=np.float64)
    best, best_d = None, np.inf
    for zone, s in sorted(checkpoint.seeds.items()):
        centre = np.nanmean(np.asarray(s.context, np.float64), axis=0) if len(s) else None
        if centre is None or centre.shape != values.shape or not np.all(np.isfinite(centre)):
            continue
        d = float(np.sum((centre - values) ** 2))
        if d < best_d:
            best, best_d = zone, d
    if best is None:
        raise ConfigError("no seed zone of the checkpoint has a usable context")
    return best


def _movement_window(
    checkpoint: Checkpoint, contexts: np.ndarray, values: np.ndarray, rng: np.random.Generator
) -> int | None:
    """With a movement context (:mod:`affectmotion.corpus.movement`), a random window of the
    zone recorded in the movement type ``values`` asks for (None: no movement context, or no
    window of that type)."""
    types = movement_types(checkpoint.context)
    if not types or len(contexts) == 0:
        return None
    names = checkpoint.context.names
    cols = [names.index(unit_name(m)) for m in types]
    want = int(np.argmax(np.asarray(values)[cols]))
    same = np.flatnonzero(np.argmax(np.asarray(contexts)[:, cols], axis=1) == want)
    return int(same[rng.integers(len(same))]) if len(same) else None


def pick_seed(
    checkpoint: Checkpoint, values: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, str, str]:
    """A seed window ``(N, D)`` from the zone nearest ``values``: (rows, zone, source)."""
    zone = nearest_zone(checkpoint, values)
    s = checkpoint.seeds[zone]
    k = _movement_window(checkpoint, s.context, values, rng)
    if k is None:
        k = int(rng.integers(len(s)))
    N = int(checkpoint.model.order)
    if s.windows.shape[1] < N:
        raise CheckpointError(
            f"the seed windows of zone {zone} are shorter than the model's order ({N})"
        )
    source = s.sources[k] if k < len(s.sources) else f"{zone}#{k}"
    return s.windows[k, -N:], zone, source


def _on_training_skeleton(
    checkpoint: Checkpoint, motion: Motion | PointMotion
) -> Motion | PointMotion:
    """A BVH motion in another channel layout of the training skeleton's joint tree (a clip
    written in the standard layout) re-expressed on the training skeleton; others unchanged."""
    sk = getattr(checkpoint.representation, "skeleton_", None)
    if not isinstance(motion, Motion) or sk is None:
        return motion
    same_tree = motion.skeleton.names == sk.names and np.array_equal(
        motion.skeleton.parents, sk.parents
    )
    return on_skeleton(motion, sk) if same_tree else motion


def seed_rows_from_motion(checkpoint: Checkpoint, motion: Motion | PointMotion) -> np.ndarray:
    """The last N frames of a motion (resampled to the model's fps) as seed rows ``(N, D)``."""
    rep = checkpoint.representation
    if rep is None:
        raise ConfigError("this checkpoint has no representation: it cannot read a seed clip")
    N = int(checkpoint.model.order)
    m = resample(_on_training_skeleton(checkpoint, motion), rep.fps_)
    if m.n_frames < N:
        raise ConfigError(
            f"seed clip {motion.name or ''!r} has {m.n_frames} frames at {rep.fps_:g} fps; "
            f"the model needs at least {N}"
        )
    return rep.transform(m)[-N:]


def root_start_of_end(checkpoint: Checkpoint, motion: Motion | PointMotion) -> RootStart:
    """Where a motion ends (heading, ground position): the start for its continuation."""
    rep = checkpoint.representation
    if rep is None:
        raise ConfigError("this checkpoint has no representation: it cannot read a seed clip")
    m = resample(_on_training_skeleton(checkpoint, motion), rep.fps_)
    return rep.root_start(m.slice(m.n_frames - 1, m.n_frames))
