"""The context coding: public affect values (valence, arousal, ... in [-1, 1]) <-> model input z.

Inside the model the context is ``value + 2`` (1, 2, 3 as in the paper) so that a neutral or low
label does not zero the gated weights. Extra context dimensions (dominance, movement type,
character style) are just more names.

With ``constant=True`` (beyond the paper) the model input gets one more unit fixed at 1. The
factor gates ``y Wy`` are linear in ``z``, so without it every gate is proportional to the
distance from ``z = 0``: along the diagonal LVLA's interactions are exactly a third of HVHA's
(``z = (1, 1)`` against ``(3, 3)``), which is why the low states come out weak. The constant
unit makes the gates affine, so each state can have interactions of its own strength.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from affectmotion.errors import ConfigError

DEFAULT_OFFSET = 2.0


@dataclass(frozen=True)
class ContextCoding:
    """Names of the context dimensions, the offset that maps public values to model inputs, and
    whether the model input ends with a constant unit."""

    names: tuple[str, ...] = ("valence", "arousal")
    offset: float = DEFAULT_OFFSET
    constant: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        if not self.names:
            raise ConfigError("the context needs at least one dimension")
        if len(set(self.names)) != len(self.names):
            raise ConfigError(f"duplicate context names: {list(self.names)}")

    @property
    def n_dims(self) -> int:
        """Public values per frame (valence, arousal, ...)."""
        return len(self.names)

    @property
    def n_inputs(self) -> int:
        """Model context units per frame (L): the public values plus the constant unit if any."""
        return len(self.names) + int(self.constant)

    def encode(self, values: np.ndarray | Sequence[float]) -> np.ndarray:
        """Public values ``(..., n_dims)`` -> model context ``z`` ``(..., n_inputs)`` (float32)."""
        v = np.asarray(values, dtype=np.float32)
        if v.shape[-1:] != (self.n_dims,):
            raise ConfigError(
                f"context has {v.shape[-1] if v.ndim else 0} values, expected {self.n_dims} "
                f"({', '.join(self.names)})"
            )
        z = v + np.float32(self.offset)
        if self.constant:
            z = np.concatenate([z, np.ones((*z.shape[:-1], 1), np.float32)], axis=-1)
        return z

    def decode(self, z: np.ndarray) -> np.ndarray:
        """Model context ``z`` -> public values."""
        z = np.asarray(z, dtype=np.float32)
        if self.constant:
            z = z[..., : self.n_dims]
        return z - np.float32(self.offset)

    def values_from_labels(self, labels: Mapping[str, object], where: str = "clip") -> np.ndarray:
        """The public context vector of a clip's labels; ConfigError if one is missing."""
        out = []
        for n in self.names:
            x = labels.get(n)
            if x is None or isinstance(x, str):
                raise ConfigError(f"{where}: no numeric label {n!r} (labels: {dict(labels)})")
            out.append(float(x))  # type: ignore[arg-type]
        return np.asarray(out, dtype=np.float32)

    def has_labels(self, labels: Mapping[str, object]) -> bool:
        return all(
            labels.get(n) is not None and not isinstance(labels.get(n), str) for n in self.names
        )

    def to_dict(self) -> dict:
        return {"names": list(self.names), "offset": float(self.offset), "constant": self.constant}

    @classmethod
    def from_dict(cls, d: Mapping) -> ContextCoding:
        return cls(
            names=tuple(d["names"]),
            offset=float(d.get("offset", DEFAULT_OFFSET)),
            constant=bool(d.get("constant", False)),
        )
