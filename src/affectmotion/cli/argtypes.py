"""argparse ``type=`` converters shared by the subcommands: numbers with a clear one-line error."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import TypeVar

N = TypeVar("N", int, float)


def number(text: str) -> float:
    """A finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def integer(text: str) -> int:
    """An integer."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def _bounded(
    name: str, parse: Callable[[str], N], ok: Callable[[N], bool], expected: str
) -> Callable[[str], N]:
    """A converter ``name``: ``parse``, then refuse values that are not ``ok`` ("must be
    ``expected``, got ...")."""

    def convert(text: str) -> N:
        value = parse(text)
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text}")
        return value

    convert.__name__ = convert.__qualname__ = name
    convert.__doc__ = f"{(parse.__doc__ or 'A value.').rstrip('.')} that is {expected}."
    return convert


positive_float = _bounded("positive_float", number, lambda v: v > 0, "a positive number")
non_negative_float = _bounded("non_negative_float", number, lambda v: v >= 0, ">= 0")
positive_int = _bounded("positive_int", integer, lambda v: v >= 1, ">= 1")
non_negative_int = _bounded("non_negative_int", integer, lambda v: v >= 0, ">= 0")
