"""Switching movement type mid-clip (beyond the paper): the model's history blended into a
recorded window of the new type.

A model with a movement context keeps the gait its last N frames are in: told to run after
walking, it walks on (measured: no recorded take goes from one movement type to another, so the
model never learnt a switch). When the commanded type changes, :class:`MovementSwitch` picks
the seed window of the new type, in the zone nearest the state, whose last frame is nearest to
the current one, and over :data:`BLEND_FRAMES` frames moves the history the model is
conditioned on linearly to it (as a motion graph blends two clips); the model then goes on in
the new type. The output frames stay the model's own, so the pose changes over the blend, not
in a jump. ``Crowd.step(..., movement=)`` switches so for every agent that names a type
(``Agent.step(..., movement=)`` for one); offline,
:func:`~affectmotion.generate.following.generate_switching` does for a schedule.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from affectmotion.affect import ContextCoding
from affectmotion.corpus.movement import check_movement, movement_types, unit_name
from affectmotion.errors import ConfigError
from affectmotion.generate.seeding import nearest_zone
from affectmotion.model.checkpoint import Checkpoint

#: frames over which the history moves to the new type's window (1/3 s at 30 fps)
BLEND_FRAMES = 10


def movement_index(checkpoint: Checkpoint, values: np.ndarray) -> np.ndarray:
    """The commanded movement type (index into the model's types) of public ``values`` (..., L):
    the largest unit."""
    names = checkpoint.context.names
    cols = [names.index(unit_name(m)) for m in movement_types(checkpoint.context)]
    return np.argmax(np.asarray(values)[..., cols], axis=-1)


def movement_changes(checkpoint: Checkpoint, values: np.ndarray) -> bool:
    """True when a model with a movement context is asked to change type in ``values`` (T, L)."""
    if not movement_types(checkpoint.context):
        return False
    return bool(np.any(np.diff(movement_index(checkpoint, values)) != 0))


#: the movement types a crowd's agents name: None, one for all, or one (or None) per agent
Movements = str | Sequence[str | None] | None


def movement_kinds(coding: ContextCoding, movement: Movements, n: int) -> np.ndarray:
    """The movement type each of ``n`` agents names (an index into the coding's types, -1:
    none) in ``movement``: None (no agent names one), one name for all, or a name or None
    per agent; an unknown name or a model without a movement context is a ConfigError."""
    kinds = np.full(n, -1, np.int64)
    if movement is None:
        return kinds
    names = [movement] * n if isinstance(movement, str) else list(movement)
    if len(names) != n:
        raise ConfigError(f"{n} agents need {n} movements (or one for all), got {len(names)}")
    index = {m: k for k, m in enumerate(movement_types(coding))}
    for i, m in enumerate(names):
        if m is not None:
            kinds[i] = index[m] if m in index else index[check_movement(coding, m)]
    return kinds


class MovementSwitch:
    """The switches of every agent of a crowd, in arrays with one row per agent: the type
    each is in (``current``, -1 before it named one), and during a blend the window it moves
    to (``window``, (B, N*D), ``width`` = N*D) and the frames of the blend left (``left``)."""

    def __init__(
        self, checkpoint: Checkpoint, width: int, n: int = 0, frames: int = BLEND_FRAMES
    ) -> None:
        self.checkpoint = checkpoint
        self.frames = int(frames)
        self.width = int(width)  # N*D: one history
        names = checkpoint.context.names
        self.units = [names.index(unit_name(m)) for m in movement_types(checkpoint.context)]
        self.current = np.full(n, -1, np.int64)
        self.window = np.zeros((n, self.width), np.float32)
        self.left = np.zeros(n, np.int64)

    def append(self) -> None:
        """One more agent (it has named no type yet)."""
        self.current = np.append(self.current, -1)
        self.window = np.concatenate([self.window, np.zeros((1, self.width), np.float32)])
        self.left = np.append(self.left, 0)

    def keep(self, keep: np.ndarray) -> None:
        """Keep only the agents where ``keep`` (B,) is True."""
        self.current, self.window = self.current[keep], self.window[keep]
        self.left = self.left[keep]

    def take(
        self, values: np.ndarray, kinds: np.ndarray, past: np.ndarray, frames: np.ndarray
    ) -> np.ndarray:
        """The public states ``values`` (B, L) with the units of the types ``kinds`` (B,)
        names (indices into the model's types, -1: none, the state's own units) set; an agent
        that names one starts in it (``frames`` 0: not seeded yet) or has its history ``past``
        (B, N*D) blended towards it (:meth:`blend`, in place)."""
        named = np.flatnonzero(kinds >= 0)
        if not len(named):
            return values
        v = values.copy()
        v[np.ix_(named, self.units)] = np.eye(len(self.units), dtype=np.float32)[kinds[named]]
        fresh = frames[named] == 0
        self.start(named[fresh], v[named[fresh]])
        self.blend(past, named[~fresh], v[named[~fresh]])
        return v

    def start(self, index: np.ndarray, values: np.ndarray) -> None:
        """Agents ``index`` start (or restart) in the types of ``values`` (len(index), L)."""
        self.current[index] = movement_index(self.checkpoint, values)
        self.left[index] = 0

    def _target(self, past: np.ndarray, values: np.ndarray, kind: int) -> np.ndarray:
        ck = self.checkpoint
        seeds = ck.seeds[nearest_zone(ck, values)]
        N, D = int(ck.model.order), past.size // int(ck.model.order)
        same = np.flatnonzero(movement_index(ck, seeds.context) == kind)
        if not len(same):
            same = np.arange(len(seeds))
        last = past.reshape(N, D)[-1]
        d = [float(np.sum((seeds.windows[k, -1] - last) ** 2)) for k in same]
        return np.asarray(seeds.windows[same[int(np.argmin(d))], -N:], np.float32).reshape(-1)

    def blend(self, past: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
        """Move the histories ``past[index]`` (rows of (B, N*D), in place) that the next frame
        is conditioned on towards the windows of the types of ``values`` (len(index), L): an
        agent whose type changed gets the new type's window, then each frame of a blend moves
        its history 1/frames-left of the way."""
        kinds = movement_index(self.checkpoint, values)
        fresh = self.current[index] < 0
        self.current[index[fresh]] = kinds[fresh]
        changed = np.flatnonzero(kinds != self.current[index])
        for j in changed:  # a new window (rare: only on a change of type)
            i = index[j]
            self.current[i] = kinds[j]
            self.window[i] = self._target(past[i], values[j], int(kinds[j]))
            self.left[i] = self.frames
        on = index[self.left[index] > 0]
        if not len(on):
            return
        w = (1.0 / self.left[on]).astype(np.float32)[:, None]
        self.left[on] -= 1
        past[on] = (1 - w) * past[on] + w * self.window[on]
