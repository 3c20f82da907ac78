"""What the benchmarks share: the clock they time with, and timing a call repeatedly.

Every benchmark times the wall clock (what a user waits for) unless it is run with
``--cpu-time``: then the CPU seconds of the process and of the child processes it has waited
for, steadier than wall time on a machine shared with other work. Each benchmark says in its
output which clock its figures are. Imports nothing heavy: ``bench_generate`` sets the BLAS
thread count before NumPy loads.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from dataclasses import dataclass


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
