"""Limit the BLAS thread pool of the running process (best effort, Linux, OpenBLAS).

The live server's work per tick is many small matrix products (a crowd of a few agents times
30 Gibbs steps). OpenBLAS spreads each over all cores by default, which on a small shared
machine costs more in waking threads than it gains: measured here, a crowd of 8 at the paper's
sizes stepped in 3.4 ms with one thread and 11 ms with two. Environment variables
(``OPENBLAS_NUM_THREADS``) only act before NumPy is imported, so this finds the OpenBLAS
libraries the process has loaded and calls their ``set_num_threads`` directly.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

_SETTERS = (
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads_64_",
    "scipy_openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
)


def loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS shared libraries mapped into this process (Linux only)."""
    maps = Path("/proc/self/maps")
    try:
        text = maps.read_text()
    except OSError:
        return []
    paths = set()
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 6 and "openblas" in parts[-1].lower() and ".so" in parts[-1]:
            paths.add(parts[-1])
    return sorted(paths)


_GETTERS = (
    "scipy_openblas_get_num_threads64_",
    "scipy_openblas_get_num_threads_64_",
    "scipy_openblas_get_num_threads",
    "openblas_get_num_threads64_",
    "openblas_get_num_threads",
)


def _call_first(lib: ctypes.CDLL, names: tuple[str, ...], *args: int) -> int | None:
    for name in names:
        fn = getattr(lib, name, None)
        if fn is not None:
            fn.argtypes = [ctypes.c_int] * len(args)
            fn.restype = ctypes.c_int if not args else None
            out = fn(*args)
            return 0 if args else int(out)
    return None


def blas_threads() -> dict[str, int]:
    """Threads of every loaded OpenBLAS, by library path."""
    out = {}
    for path in loaded_openblas():
        try:
            n = _call_first(ctypes.CDLL(path), _GETTERS)
        except OSError:
            continue
        if n is not None:
            out[path] = n
    return out


def limit_blas_threads(n: int, libraries: list[str] | None = None) -> list[str]:
    """Set every loaded OpenBLAS (or those of ``libraries``) to ``n`` threads; returns the
    libraries changed (empty when none was found or the platform does not allow it)."""
    changed = []
    for path in loaded_openblas() if libraries is None else libraries:
        try:
            done = _call_first(ctypes.CDLL(path), _SETTERS, int(n))
        except OSError:
            continue
        if done is not None:
            changed.append(path)
    return changed
