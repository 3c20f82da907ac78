"""What the benchmarks share: the clock they time with, and timing a call repeatedly.

Every benchmark times the wall clock (what a user waits for) unless it is run with
``--cpu-time``: then the CPU seconds of the process and of the child processes it has waited
for, steadier than wall time on a machine shared with other work. Each benchmark says in its
output which clock its figures are. Imports nothing heavy: ``bench_generate`` sets the BLAS
thread count before NumPy loads.

The plain reference this project's speed is judged against, ``../shared/bench/naive_fcrbm.py``
(the paper's equations in NumPy, each product once per batch), is found by
:func:`reference_path` and imported by :func:`load_reference`, so that it runs in the same
process, with the same BLAS threads, interleaved with the project's code (:func:`ratio_line`).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType


def _cpu_seconds() -> float:
    """CPU seconds of this process (all its threads) and of its finished children."""
    t = os.times()
    return time.process_time() + t.children_user + t.children_system


@dataclass(frozen=True)
class Clock:
    """A clock to time with: its name, as the output says it, and its reading in seconds."""

    name: str
    now: Callable[[], float]

    def time(self, fn: Callable[[], object]) -> float:
        """Seconds one call of ``fn`` takes."""
        t0 = self.now()
        fn()
        return self.now() - t0

    def best_of(self, fn: Callable[[], object], repeats: int) -> float:
        """The least seconds of ``repeats`` calls of ``fn`` (the machine's noise only adds)."""
        return min(self.time(fn) for _ in range(max(1, repeats)))

    def calls(self, fn: Callable[[], object], seconds: float, min_calls: int = 3) -> list[float]:
        """Call ``fn`` again and again for about ``seconds`` of wall time (at least
        ``min_calls`` times); the seconds of every call."""
        times: list[float] = []
        start = time.perf_counter()
        while len(times) < min_calls or time.perf_counter() - start < seconds:
            times.append(self.time(fn))
        return times


WALL = Clock("wall clock", time.perf_counter)
CPU = Clock("CPU time", _cpu_seconds)


def add_clock_option(parser: argparse.ArgumentParser) -> None:
    """``--cpu-time``: time CPU seconds instead of the wall clock."""
    parser.add_argument(
        "--cpu-time",
        action="store_true",
        help="time the CPU seconds of this process and its children instead of the wall clock",
    )


def clock_of(args: argparse.Namespace) -> Clock:
    """The clock ``--cpu-time`` chose; printed once, so the output says what its times are."""
    clock = CPU if getattr(args, "cpu_time", False) else WALL
    print(f"timing: {clock.name}", flush=True)
    return clock


REFERENCE_NAME = "bench/naive_fcrbm.py"


def add_reference_option(parser: argparse.ArgumentParser) -> None:
    """``--reference PATH``: the plain reference implementation to time beside the project."""
    parser.add_argument(
        "--reference",
        default=None,
        help="the plain NumPy FCRBM timed beside the project (default: "
        f"$AFFECTMOTION_DATA/../{REFERENCE_NAME}, else ../shared/{REFERENCE_NAME})",
    )


def reference_path(explicit: str | None = None) -> Path:
    """Where the reference is: ``explicit``, else next to the data root
    (``$AFFECTMOTION_DATA/..``), else ``../shared`` beside this checkout or the current folder."""
    if explicit:
        path = Path(explicit).expanduser()
        if not path.is_file():
            raise SystemExit(f"--reference {explicit}: no such file")
        return path.resolve()
    candidates = []
    if os.environ.get("AFFECTMOTION_DATA"):
        candidates.append(Path(os.environ["AFFECTMOTION_DATA"]).expanduser().parent)
    candidates += [Path(__file__).resolve().parents[2] / "shared", Path.cwd().parent / "shared"]
    for root in candidates:
        if (root / REFERENCE_NAME).is_file():
            return (root / REFERENCE_NAME).resolve()
    looked = ", ".join(str(c / REFERENCE_NAME) for c in candidates)
    raise SystemExit(f"the plain reference was not found (looked in {looked}); pass --reference")


def load_reference(path: Path) -> ModuleType:
    """The reference script imported as a module (its ``train`` and ``gen`` functions)."""
    spec = importlib.util.spec_from_file_location("naive_fcrbm", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{path}: cannot be imported")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def ratio_line(label: str, project: Sequence[float], reference: Sequence[float], unit: str) -> str:
    """One line of interleaved rounds: each side's median and best, and the ratio
    project / reference of the medians and of the per-round ratios' median (``unit`` names
    the figure, e.g. ``s/frame``; for a rate the ratio reads as a speed-up)."""
    per_round = [p / r for p, r in zip(project, reference, strict=True)]
    return (
        f"{label}: project {statistics.median(project):.4g} (best {_best(project, unit):.4g}) "
        f"| reference {statistics.median(reference):.4g} (best {_best(reference, unit):.4g}) "
        f"{unit} | ratio {statistics.median(project) / statistics.median(reference):.2f} "
        f"(median of {len(per_round)} rounds' ratios {statistics.median(per_round):.2f})"
    )


def _best(xs: Sequence[float], unit: str) -> float:
    """The best of some figures: the least time, or the highest rate (``.../s``)."""
    return max(xs) if unit.endswith("/s") else min(xs)
