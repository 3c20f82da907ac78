"""The ``movement`` label (beyond the paper): the movement type as one-hot context units.

A clip's ``movement`` label names its movement type (``walk``, ``walk-back``, ``walk-left``,
``walk-right``, ``run``, ``dash`` in the ``bandai-locomotion`` corpus; any names in a user
manifest's ``movement`` column). Asked for with ``--context valence arousal movement``, the one
label becomes one context unit per movement type of the corpus, named ``movement:<type>``, 1 for
the clip's type and 0 for the others. The units are *implied*
(:class:`~affectmotion.affect.ContextCoding`): a caller who gives only valence and arousal gets
the default movement type (``walk`` where the corpus has it), and one who names a movement type
(``generate --movement run``, a schedule's ``movement`` column, ``Agent.step(...,
movement='run')``) sets the units to that type's one-hot vector.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from affectmotion.affect import AffectTable, ContextCoding
from affectmotion.corpus.clip import Clip
from affectmotion.errors import ConfigError

MOVEMENT = "movement"
PREFIX = "movement:"
#: Bandai dataset-1's locomotion contents, in the order their units take
LOCOMOTION = ("walk", "walk-back", "walk-left", "walk-right", "run", "dash")
DEFAULT_MOVEMENT = "walk"


def unit_name(movement: str) -> str:
    """The context unit of one movement type: ``movement:<type>``."""
    return f"{PREFIX}{movement}"


def movement_types(coding: ContextCoding | Sequence[str]) -> tuple[str, ...]:
    """The movement types a coding (or a list of context names) has units for, in order."""
    names = coding.names if isinstance(coding, ContextCoding) else tuple(coding)
    return tuple(n[len(PREFIX) :] for n in names if n.startswith(PREFIX))


def default_movement(coding: ContextCoding) -> str | None:
    """The movement type a caller who names none gets (None: the coding has no movement)."""
    for m in movement_types(coding):
        table = coding.implied.get(unit_name(m))
        if table is not None and table.lo == 1.0:
            return m
    return None


def corpus_movements(clips: Sequence[Clip]) -> tuple[str, ...]:
    """The movement types of ``clips``' ``movement`` labels: the Bandai ones in their order,
    then any others sorted; ConfigError if a clip has none."""
    found: set[str] = set()
    for c in clips:
        m = c.labels.get(MOVEMENT)
        if not isinstance(m, str) or not m.strip():
            raise ConfigError(
                f"clip {c.name}: no {MOVEMENT!r} label (a manifest column naming its movement "
                f"type, e.g. {', '.join(LOCOMOTION)}), needed by the movement context"
            )
        found.add(m.strip())
    return tuple(m for m in LOCOMOTION if m in found) + tuple(sorted(found - set(LOCOMOTION)))


def expand_context(names: Sequence[str], types: Sequence[str]) -> tuple[str, ...]:
    """Context names with ``movement`` replaced by one unit per movement type."""
    out: list[str] = []
    for n in names:
        out.extend(unit_name(m) for m in types) if n == MOVEMENT else out.append(n)
    return tuple(out)


def add_movement_units(clips: Sequence[Clip], types: Sequence[str]) -> None:
    """Label every clip (in place) with its one-hot movement units over ``types``."""
    for c in clips:
        own = str(c.labels.get(MOVEMENT, "")).strip()
        if own not in types:
            raise ConfigError(
                f"clip {c.name}: movement {own!r} is not one of the model's ({', '.join(types)})"
            )
        for m in types:
            c.labels[unit_name(m)] = 1.0 if m == own else 0.0


def with_movement_table(coding: ContextCoding, default: str | None = None) -> ContextCoding:
    """``coding`` with its movement units implied: the ``default`` type (``walk`` where the
    coding has it, else its first type) when a caller names none."""
    types = movement_types(coding)
    if not types:
        return coding
    default = default or (DEFAULT_MOVEMENT if DEFAULT_MOVEMENT in types else types[0])
    if default not in types:
        raise ConfigError(f"movement {default!r}: choose one of {', '.join(types)}")
    tables = {}
    for m in types:
        x = 1.0 if m == default else 0.0
        tables[unit_name(m)] = AffectTable(((x, x, x),) * 3, x, x)
    return replace(coding, implied={**coding.implied, **tables})


def check_movement(
    coding: ContextCoding | Sequence[str], movement: str, where: str = "movement"
) -> str:
    """``movement`` if the model (a coding or its context names) has it; ConfigError (one
    line, naming the choices) if not."""
    types = movement_types(coding)
    if not types:
        raise ConfigError(
            f"{where} {movement!r}: this model has no movement context (try --model "
            "bandai-locomotion)"
        )
    if movement not in types:
        raise ConfigError(
            f"{where} {movement!r}: unknown movement; choose one of {', '.join(types)}"
        )
    return movement


def movement_units(
    coding: ContextCoding | Sequence[str], movement: str, where: str = "movement"
) -> dict[str, float]:
    """The one-hot unit values (name -> value) of one movement type of ``coding`` (a coding or
    its context names)."""
    check_movement(coding, movement, where)
    return {unit_name(m): 1.0 if m == movement else 0.0 for m in movement_types(coding)}


def movement_of_values(coding: ContextCoding, values: Mapping[str, float] | np.ndarray) -> str:
    """The movement type whose unit is largest in public context ``values`` (a vector in the
    coding's order, or name -> value)."""
    types = movement_types(coding)
    if not types:
        raise ValueError("the coding has no movement units")
    if isinstance(values, Mapping):
        scores = [float(values.get(unit_name(m), 0.0)) for m in types]
    else:
        v = np.asarray(values)
        scores = [float(v[coding.names.index(unit_name(m))]) for m in types]
    return types[int(np.argmax(scores))]


def movement_context(
    coding: ContextCoding, values: Sequence[float], movement: str, where: str = "movement"
) -> np.ndarray:
    """Every public context value ``(n_dims,)`` of a state: ``values`` (valence, arousal, then
    the other dimensions in the coding's order, implied ones optional) with the movement units
    set to ``movement``'s one-hot vector."""
    units = movement_units(coding, movement, where)
    v = np.asarray(values, dtype=np.float32)
    if v.shape != (coding.n_dims,):
        v = coding.complete(v, coding.commanded)
    out = v.copy()
    for name, x in units.items():
        out[coding.names.index(name)] = x
    return out
