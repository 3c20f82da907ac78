"""Switching movement type mid-clip (beyond the paper): the model's history blended into a
recorded window of the new type.

A model with a movement context keeps the gait its last N frames are in: told to run after
walking, it walks on (measured: no recorded take goes from one movement type to another, so the
model never learnt a switch). When the commanded type changes, :class:`MovementSwitch` picks
the seed window of the new type, in the zone nearest the state, whose last frame is nearest to
the current one, and over :data:`BLEND_FRAMES` frames moves the history the model is
conditioned on linearly to it (as a motion graph blends two clips); the model then goes on in
the new type. The output frames stay the model's own, so the pose changes over the blend, not
in a jump. ``Agent.step(..., movement=)`` switches so; offline,
:func:`~affectmotion.generate.following.generate_switching` does for a schedule.
"""

from __future__ import annotations

import numpy as np

from affectmotion.corpus.movement import movement_types, unit_name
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


class MovementSwitch:
    """One agent's switches: the type it is in and, during a blend, the window it moves to."""

    def __init__(self, checkpoint: Checkpoint, frames: int = BLEND_FRAMES) -> None:
        self.checkpoint = checkpoint
        self.frames = int(frames)
        self.current: int | None = None
        self._window: np.ndarray | None = None
        self._left = 0

    def start(self, values: np.ndarray) -> None:
        """The agent starts (or restarts) in the type of ``values``."""
        self.current = int(movement_index(self.checkpoint, values))
        self._left = 0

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

    def blend(self, past: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The history ``past`` (N*D,) to condition the next frame on in state ``values`` (L,)."""
        kind = int(movement_index(self.checkpoint, values))
        if self.current is None:
            self.current = kind
        if kind != self.current:
            self.current = kind
            self._window = self._target(past, values, kind)
            self._left = self.frames
        if self._left <= 0 or self._window is None:
            return past
        w = np.float32(1.0 / self._left)
        self._left -= 1
        return ((1 - w) * past + w * self._window).astype(np.float32)
