"""Which raw feature column is which: the named column layout of a representation's rows.

A representation's raw features (every dimension, before the constant ones are dropped and the
rest standardised; ``Representation.all_names_``) are, in order:

- ``root.heading_delta``, ``root.velocity.side``, ``root.velocity.forward``: the root's heading
  change and ground velocity in the heading frame (:mod:`~affectmotion.representation.root`);
- ``root.height``: the root's height;
- joint rotations only: ``root.tilt.{x,y,z}``, the root's rotation without its heading (an
  exponential map);
- one 3-vector per part: each joint's exponential map (``<joint>.expmap.{x,y,z}``) or each
  non-root point's position relative to the root in the heading frame (``<point>.{x,y,z}``).

Everything that reads or writes these columns goes through :class:`ColumnLayout`, so no code
outside this package slices rows by position.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

ROOT_DELTAS = ("root.heading_delta", "root.velocity.side", "root.velocity.forward")
HEIGHT = "root.height"


@dataclass(frozen=True)
class ColumnLayout:
    """The raw feature columns of one representation.

    ``parts`` names the 3-vectors after the root (joints or points), ``suffix`` how their
    columns are named (``".expmap"`` for joint rotations, ``""`` for points) and ``tilt``
    whether the root's tilt is a feature."""

    parts: tuple[str, ...]
    suffix: str
    tilt: bool

    @classmethod
    def rotations(cls, joints: Sequence[str]) -> ColumnLayout:
        """Root, tilt, then one exponential map per joint."""
        return cls(tuple(joints), ".expmap", True)

    @classmethod
    def points(cls, points: Sequence[str]) -> ColumnLayout:
        """Root, then one root-relative position per (non-root) point."""
        return cls(tuple(points), "", False)

    # -- where things are --------------------------------------------------------------------
    @property
    def root_deltas(self) -> slice:
        """Heading change, side and forward velocity."""
        return slice(0, 3)

    @property
    def height(self) -> int:
        return 3

    @property
    def tilt_columns(self) -> slice:
        """The root tilt's exponential map (empty without tilt)."""
        return slice(4, 7) if self.tilt else slice(4, 4)

    @property
    def part_columns(self) -> slice:
        """Every part's 3-vector, part after part."""
        start = self.tilt_columns.stop
        return slice(start, start + 3 * len(self.parts))

    @property
    def names(self) -> list[str]:
        """The name of every raw column, in order."""
        names = [*ROOT_DELTAS, HEIGHT]
        if self.tilt:
            names += [f"root.tilt.{a}" for a in "xyz"]
        names += [f"{p}{self.suffix}.{a}" for p in self.parts for a in "xyz"]
        return names

    # -- reading and writing -----------------------------------------------------------------
    def assemble(
        self, deltas: np.ndarray, height: np.ndarray, tilt: np.ndarray | None, parts: np.ndarray
    ) -> np.ndarray:
        """Raw rows ``(F, len(names))`` from ``deltas`` (F, 3), ``height`` (F, 1), ``tilt``
        (F, 3) (None without tilt) and ``parts`` (F, 3 * len(parts))."""
        blocks = [deltas, height] + ([tilt] if self.tilt else []) + [parts]
        return np.concatenate(blocks, axis=1)

    def deltas_of(self, raw: np.ndarray) -> np.ndarray:
        """``(F, 3)`` heading change, side and forward velocity."""
        return raw[:, self.root_deltas]

    def height_of(self, raw: np.ndarray) -> np.ndarray:
        """``(F,)`` root height."""
        return raw[:, self.height]

    def tilt_of(self, raw: np.ndarray) -> np.ndarray:
        """``(F, 3)`` root tilt exponential maps."""
        return raw[:, self.tilt_columns]

    def parts_of(self, raw: np.ndarray) -> np.ndarray:
        """``(F, len(parts), 3)`` every part's 3-vector."""
        return raw[:, self.part_columns].reshape(len(raw), len(self.parts), 3)
