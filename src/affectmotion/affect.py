"""The affect vocabulary (zones, levels, the paper's transitions) and the context coding.

The context coding: public affect values (valence, arousal, ... in [-1, 1]) <-> model input z.

Inside the model the context is ``value + 2`` (1, 2, 3 as in the paper) so that a neutral or low
label does not zero the gated weights. Extra context dimensions (dominance, movement type,
character style) are just more names.

With ``constant=True`` (beyond the paper) the model input gets one more unit fixed at 1. The
factor gates ``y Wy`` are linear in ``z``, so without it every gate is proportional to the
distance from ``z = 0``: along the diagonal LVLA's interactions are exactly a third of HVHA's
(``z = (1, 1)`` against ``(3, 3)``), which is why the low states come out weak. The constant
unit makes the gates affine, so each state can have interactions of its own strength.

An *implied* dimension (beyond the paper; ``tempo`` is the one the project trains) is a context
unit the training clips carry a measured value for, but a caller need not give: when it is left
out, its value comes from an :class:`AffectTable` of the training zones' means, interpolated in
valence and arousal. Giving it explicitly overrides the table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from affectmotion.errors import ConfigError

DEFAULT_OFFSET = 2.0


def _segment(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Grid segment (0: [-1, 0], 1: [0, 1]) and position in it; outside [-1, 1] the end
    segment goes on (the position is then below 0 or above 1: linear extrapolation)."""
    i = np.clip(np.floor(x + 1.0), 0, 1).astype(np.intp)
    return i, x + 1.0 - i


@dataclass(frozen=True)
class AffectTable:
    """A value per affect zone on the 3 x 3 grid (rows valence -1, 0, 1; columns arousal -1, 0,
    1), read anywhere by bilinear interpolation, extrapolated linearly beyond +-1 and kept within
    ``[lo, hi]`` (the range of values the model was trained on, so that an exaggerated state
    does not ask for a tempo no clip had). Where every row rises with arousal, so does the table
    at every valence, extrapolation included (up to the bounds)."""

    values: tuple[tuple[float, float, float], ...]
    lo: float = -np.inf
    hi: float = np.inf

    def __post_init__(self) -> None:
        t = np.asarray(self.values, dtype=np.float64)
        if t.shape != (3, 3) or not np.all(np.isfinite(t)):
            raise ConfigError(f"an affect table is 3 x 3 finite numbers, got {self.values!r}")
        if not float(self.lo) <= t.min() <= t.max() <= float(self.hi):
            raise ConfigError(f"affect table bounds [{self.lo}, {self.hi}] exclude its values")
        object.__setattr__(self, "values", tuple(tuple(float(x) for x in r) for r in t))
        object.__setattr__(self, "lo", float(self.lo))
        object.__setattr__(self, "hi", float(self.hi))

    def to_dict(self) -> dict:
        out: dict = {"values": [list(r) for r in self.values]}
        for k in ("lo", "hi"):
            if np.isfinite(getattr(self, k)):
                out[k] = getattr(self, k)
        return out

    @classmethod
    def from_dict(cls, d: Mapping) -> AffectTable:
        return cls(
            tuple(map(tuple, d["values"])),
            float(d.get("lo", -np.inf)),
            float(d.get("hi", np.inf)),
        )

    @classmethod
    def from_zone_means(
        cls, means: Mapping[tuple[int, int], float], lo: float = -np.inf, hi: float = np.inf
    ) -> AffectTable:
        """From the means of the zones that have data, keyed by (valence, arousal) level in
        {-1, 0, 1}; a zone without data gets the additive fit's value (its valence row's and
        arousal column's effects estimated from the zones that have data)."""
        t = np.full((3, 3), np.nan)
        for (v, a), x in means.items():
            t[int(v) + 1, int(a) + 1] = float(x)
        have = np.isfinite(t)
        if have.sum() < 5 or not have.any(axis=0).all() or not have.any(axis=1).all():
            raise ConfigError(
                "an affect table needs data in every valence row and arousal column and in at "
                f"least 5 zones, got {int(have.sum())} zones"
            )
        # additive model t[i, j] = r_i + c_j, least squares over the zones that have data
        rows, cols = np.nonzero(have)
        X = np.zeros((len(rows), 6))
        X[np.arange(len(rows)), rows] = 1.0
        X[np.arange(len(rows)), 3 + cols] = 1.0
        coef = np.linalg.lstsq(X, t[rows, cols], rcond=None)[0]
        fit = coef[:3, None] + coef[None, 3:]
        return cls(tuple(map(tuple, np.clip(np.where(have, t, fit), lo, hi))), lo, hi)

    def __call__(self, valence: np.ndarray | float, arousal: np.ndarray | float) -> np.ndarray:
        t = np.asarray(self.values)
        i, s = _segment(np.asarray(valence, dtype=np.float64))
        j, u = _segment(np.asarray(arousal, dtype=np.float64))
        out = (
            (1 - s) * (1 - u) * t[i, j]
            + s * (1 - u) * t[i + 1, j]
            + (1 - s) * u * t[i, j + 1]
            + s * u * t[i + 1, j + 1]
        )
        return np.clip(out, self.lo, self.hi)


@dataclass(frozen=True)
class ContextCoding:
    """Names of the context dimensions, the offset that maps public values to model inputs,
    whether the model input ends with a constant unit, and the dimensions implied by valence and
    arousal when a caller leaves them out (name -> table)."""

    names: tuple[str, ...] = ("valence", "arousal")
    offset: float = DEFAULT_OFFSET
    constant: bool = False
    implied: Mapping[str, AffectTable] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        if not self.names:
            raise ConfigError("the context needs at least one dimension")
        if len(set(self.names)) != len(self.names):
            raise ConfigError(f"duplicate context names: {list(self.names)}")
        object.__setattr__(self, "implied", dict(self.implied))
        stray = sorted(set(self.implied) - set(self.names))
        if stray:
            raise ConfigError(f"implied context {stray} not among the names {list(self.names)}")
        if self.implied and not {"valence", "arousal"} <= set(self.names) - set(self.implied):
            raise ConfigError("implied context dimensions need valence and arousal to read from")

    @property
    def commanded(self) -> tuple[str, ...]:
        """The dimensions a caller must give (the names less the implied ones), in order."""
        return tuple(n for n in self.names if n not in self.implied)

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

    def complete(self, values: np.ndarray | Sequence[float], given: Sequence[str]) -> np.ndarray:
        """Values ``(..., len(given))`` of the dimensions ``given`` -> every dimension
        ``(..., n_dims)`` in order, the implied ones not given read from their tables."""
        v = np.asarray(values, dtype=np.float32)
        given = tuple(given)
        if v.shape[-1:] != (len(given),):
            raise ConfigError(
                f"{v.shape[-1] if v.ndim else 0} context values for {len(given)} names "
                f"({', '.join(given)})"
            )
        missing = [n for n in self.names if n not in given and n not in self.implied]
        if missing:
            raise ConfigError(
                f"no values for the context dimension(s) {', '.join(missing)} "
                f"(the model's context: {', '.join(self.names)})"
            )
        va = None
        cols = []
        for n in self.names:
            if n in given:
                cols.append(v[..., given.index(n)])
                continue
            if va is None:
                va = (v[..., given.index("valence")], v[..., given.index("arousal")])
            cols.append(self.implied[n](*va).astype(np.float32))
        return np.stack(cols, axis=-1)

    def from_affect(self, valence: np.ndarray | float, arousal: np.ndarray | float) -> np.ndarray:
        """Public values ``(..., n_dims)`` for valence and arousal alone: the implied dimensions
        from their tables, any other dimension at 0."""
        given = self.commanded
        out = np.zeros((*np.broadcast_shapes(np.shape(valence), np.shape(arousal)), len(given)))
        out[..., given.index("valence")] = valence
        out[..., given.index("arousal")] = arousal
        return self.complete(out, given)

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
        out = {"names": list(self.names), "offset": float(self.offset), "constant": self.constant}
        if self.implied:
            out["implied"] = {n: t.to_dict() for n, t in self.implied.items()}
        return out

    @classmethod
    def from_dict(cls, d: Mapping) -> ContextCoding:
        return cls(
            names=tuple(d["names"]),
            offset=float(d.get("offset", DEFAULT_OFFSET)),
            constant=bool(d.get("constant", False)),
            implied={n: AffectTable.from_dict(t) for n, t in d.get("implied", {}).items()},
        )


# -- the paper's vocabulary -----------------------------------------------------------------
LEVEL_CODES = {-1: "L", 0: "N", 1: "H"}
# the paper's nine zones, valence-major, high first: HVHA HVNA HVLA NVHA ... LVLA
ZONES = [f"{v}V{a}A" for v in "HNL" for a in "HNL"]


#: a value above this is high, below minus this low, else neutral (the thirds of [-1, 1])
LEVEL_THRESHOLD = 1.0 / 3.0


def level_of(value: float) -> int:
    """Affect level of a value in [-1, 1]: -1 below -1/3, +1 above 1/3, else 0."""
    if value > LEVEL_THRESHOLD:
        return 1
    if value < -LEVEL_THRESHOLD:
        return -1
    return 0


def levels_of(values: np.ndarray | Sequence[float] | float) -> np.ndarray:
    """:func:`level_of` of every element: an int64 array of -1 / 0 / +1 of the same shape."""
    v = np.asarray(values, dtype=np.float64)
    return np.where(v > LEVEL_THRESHOLD, 1, np.where(v < -LEVEL_THRESHOLD, -1, 0)).astype(np.int64)


def zone_code(valence_level: int, arousal_level: int) -> str:
    """The zone code of a pair of levels, e.g. ``zone_code(1, -1) == 'HVLA'``."""
    return f"{LEVEL_CODES[int(valence_level)]}V{LEVEL_CODES[int(arousal_level)]}A"


def zone_of(valence: float, arousal: float) -> str:
    """The zone code of a valence/arousal pair, e.g. ``zone_of(1, -1) == 'HVLA'``."""
    return zone_code(level_of(valence), level_of(arousal))


def zone_centre(zone: str) -> tuple[float, float]:
    """Valence and arousal at the centre of a zone code such as ``'LVNA'``."""
    inverse = {c: v for v, c in LEVEL_CODES.items()}
    if len(zone) != 4 or zone[1] != "V" or zone[3] != "A" or zone[0] not in inverse:
        raise ValueError(f"not a zone code: {zone!r} (expected e.g. HVHA, NVLA)")
    if zone[2] not in inverse:
        raise ValueError(f"not a zone code: {zone!r} (expected e.g. HVHA, NVLA)")
    return float(inverse[zone[0]]), float(inverse[zone[2]])


#: the paper's Fig. 5 transitions (source zone, target zone)
PAPER_TRANSITIONS = [("HVHA", "HVLA"), ("HVHA", "LVHA"), ("HVNA", "LVNA"), ("NVHA", "NVLA")]
#: the transitions ``affectmotion evaluate`` scores (source zone, target zone), not the paper's
#: Fig. 5 set: both dimensions at once along the diagonal in each direction, then valence alone
#: and arousal alone, each from low to high, so every step response has a dimension that moves
EVALUATION_TRANSITIONS = [("LVLA", "HVHA"), ("HVHA", "LVLA"), ("LVNA", "HVNA"), ("NVLA", "NVHA")]
