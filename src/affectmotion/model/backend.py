"""Compute backends: one thin array namespace over NumPy (default) or PyTorch (CPU or CUDA).

The model code is written once against :class:`Backend`. Arrays of both libraries already share
the operators the equations need (``@``, ``*``, ``+``, ``-``, ``.T``, in-place ``+=``/``*=``,
slicing); the namespace adds the handful of functions whose names differ (sum, sigmoid,
softplus, concatenation, conversion). Randomness never comes from the backend: random numbers
are drawn from a ``numpy.random.Generator`` and moved to the device, so both backends see the
same draws and a run is repeatable on either.

PyTorch is optional: it is imported only when a torch backend is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from affectmotion.errors import ConfigError

Array = Any  # numpy.ndarray or torch.Tensor, float32


class Backend:
    """Array functions for one library and device. Subclasses: NumpyBackend, TorchBackend."""

    name: str = "abstract"
    device: str = "cpu"
    dtype: Any = np.dtype("float32")  # a numpy or torch dtype

    # conversion -----------------------------------------------------------------------------
    def asarray(self, x: Array) -> Array:
        """``x`` (any array-like) as an array of this backend's library, device and dtype."""
        raise NotImplementedError

    def to_numpy(self, x: Array) -> np.ndarray:
        raise NotImplementedError

    def zeros(self, shape: Sequence[int]) -> Array:
        raise NotImplementedError

    def copy(self, x: Array) -> Array:
        raise NotImplementedError

    # elementwise and reductions -------------------------------------------------------------
    def sigmoid(self, x: Array) -> Array:
        raise NotImplementedError

    def softplus(self, x: Array) -> Array:
        raise NotImplementedError

    def sum(self, x: Array, axis: int | None = None) -> Array:
        raise NotImplementedError

    def concat(self, xs: Sequence[Array], axis: int = 0) -> Array:
        raise NotImplementedError

    def contiguous(self, x: Array) -> Array:
        """``x`` in row-major memory (a copy of a transposed view, e.g. for repeated products)."""
        raise NotImplementedError

    def greater(self, x: Array, y: Array) -> Array:
        """``(x > y)`` as float32 (the Bernoulli sample ``h = p > u``)."""
        raise NotImplementedError

    def axpy(self, a: float, x: Array, y: Array, scratch: Array | None = None) -> None:
        """``y += a * x`` in place; ``scratch`` (shaped like x, may be x itself) spares a
        temporary where the library needs one."""
        y += a * x

    def item(self, x: Array) -> float:
        return float(self.to_numpy(x))

    def all_finite(self, x: Array) -> bool:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(device={self.device!r})"


class NumpyBackend(Backend):
    """NumPy float32 (the default; uses the BLAS NumPy was built with). ``dtype="float64"``
    is for numerical tests only."""

    name = "numpy"
    device = "cpu"

    def __init__(self, dtype: str = "float32") -> None:
        self.dtype = np.dtype(dtype)

    def asarray(self, x: Array) -> np.ndarray:
        return np.asarray(x, dtype=self.dtype)

    def to_numpy(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x)

    def zeros(self, shape: Sequence[int]) -> np.ndarray:
        return np.zeros(tuple(shape), dtype=self.dtype)

    def copy(self, x: np.ndarray) -> np.ndarray:
        return np.array(x, dtype=self.dtype, copy=True)

    def sigmoid(self, x: np.ndarray) -> np.ndarray:
        # 1/2 + tanh(x/2)/2: NumPy's tanh is vectorised (SIMD), ~10x faster than scipy's expit
        # on float32; equal to within 2 ulp
        half = self.dtype.type(0.5)
        y = np.multiply(x, half)
        np.tanh(y, out=y)
        y *= half
        y += half
        return y

    def softplus(self, x: np.ndarray) -> np.ndarray:
        return np.logaddexp(self.dtype.type(0.0), x)

    def sum(self, x: np.ndarray, axis: int | None = None) -> np.ndarray:
        return np.sum(x, axis=axis)

    def concat(self, xs: Sequence[np.ndarray], axis: int = 0) -> np.ndarray:
        return np.concatenate(list(xs), axis=axis)

    def contiguous(self, x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x)

    def greater(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x > y).astype(self.dtype)

    def axpy(
        self, a: float, x: np.ndarray, y: np.ndarray, scratch: np.ndarray | None = None
    ) -> None:
        # NumPy's own ufuncs only: calling SciPy's BLAS here would wake a second OpenBLAS
        # thread pool that fights NumPy's for the cores (3-5x slower with 2 threads)
        if scratch is None:
            y += y.dtype.type(a) * x
        else:
            np.multiply(x, y.dtype.type(a), out=scratch)
            y += scratch

    def all_finite(self, x: np.ndarray) -> bool:
        return bool(np.isfinite(x).all())


class TorchBackend(Backend):
    """PyTorch float32 on ``cpu`` or ``cuda`` (``cuda:N``); ``dtype="float64"`` for tests."""

    name = "torch"

    def __init__(self, device: str = "cpu", dtype: str = "float32") -> None:
        try:
            import torch
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ConfigError(
                "the torch backend needs PyTorch: pip install 'affectmotion[torch]'"
            ) from exc
        self.torch = torch
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise ConfigError(f"device {device!r} asked for, but PyTorch sees no CUDA device")
        self.device = device
        self._device = torch.device(device)
        self.dtype = {"float32": torch.float32, "float64": torch.float64}[str(dtype)]

    def asarray(self, x: Array) -> Array:
        torch = self.torch
        if isinstance(x, torch.Tensor):
            return x.to(device=self._device, dtype=self.dtype)
        return torch.as_tensor(np.asarray(x), device=self._device).to(self.dtype)

    def to_numpy(self, x: Array) -> np.ndarray:
        if isinstance(x, self.torch.Tensor):
            return x.detach().cpu().numpy()
        return np.asarray(x)

    def zeros(self, shape: Sequence[int]) -> Array:
        return self.torch.zeros(tuple(shape), dtype=self.dtype, device=self._device)

    def copy(self, x: Array) -> Array:
        return self.asarray(x).clone()

    def sigmoid(self, x: Array) -> Array:
        return self.torch.sigmoid(x)

    def softplus(self, x: Array) -> Array:
        # log(1 + e^x) without overflow, the same formula as np.logaddexp(0, x)
        return self.torch.clamp(x, min=0) + self.torch.log1p(self.torch.exp(-self.torch.abs(x)))

    def sum(self, x: Array, axis: int | None = None) -> Array:
        return x.sum() if axis is None else x.sum(dim=axis)

    def concat(self, xs: Sequence[Array], axis: int = 0) -> Array:
        return self.torch.cat(list(xs), dim=axis)

    def contiguous(self, x: Array) -> Array:
        return x.contiguous()

    def greater(self, x: Array, y: Array) -> Array:
        return (x > y).to(self.dtype)

    def axpy(self, a: float, x: Array, y: Array, scratch: Array | None = None) -> None:
        y.add_(x, alpha=a)

    def all_finite(self, x: Array) -> bool:
        return bool(self.torch.isfinite(x).all().item())


_NUMPY = NumpyBackend()


def get_backend(
    backend: str | Backend | None = None, device: str | None = None, dtype: str = "float32"
) -> Backend:
    """Pick a backend: ``"numpy"`` (default) or ``"torch"``; ``device="cuda"`` implies torch.

    ``device`` is ``"cpu"`` (default), ``"cuda"`` or ``"cuda:N"``. NumPy runs on the CPU only.
    ``dtype`` stays float32 for models; float64 exists for numerical checks.
    """
    if isinstance(backend, Backend):
        return backend
    device = device or "cpu"
    if backend is None:
        backend = "torch" if device.startswith("cuda") else "numpy"
    if backend == "numpy":
        if device != "cpu":
            raise ConfigError(f"the numpy backend runs on the cpu only, not {device!r}")
        return _NUMPY if dtype == "float32" else NumpyBackend(dtype)
    if backend == "torch":
        if not (device == "cpu" or device.startswith("cuda")):
            raise ConfigError(f"unknown device {device!r}; expected cpu, cuda or cuda:N")
        return TorchBackend(device, dtype)
    raise ConfigError(f"unknown backend {backend!r}; expected numpy or torch")


def torch_available() -> bool:
    """True when PyTorch can be imported (the torch backend and its tests need it)."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True
