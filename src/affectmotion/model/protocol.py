"""What the layers above need from a model, as ``typing.Protocol`` classes (no model imports).

- :class:`Predictor`: every model the evaluation compares (FCRBM, CRBM, LinearAR, RepeatLast):
  the next frame from the past and the context, and a free run from a seed.
- :class:`ConditionalRBM`: a Gibbs-sampled model (FCRBM, CRBM), what the sampler, the trainer and
  checkpoints use: sizes, parameters, CD-k statistics and :meth:`~ConditionalRBM.sampling_kernel`.
- :class:`SamplingKernel`: one generated frame per stream from given random draws.
- :class:`FrameData`: the training frames a least-squares fit reads (training's ``TrainingSet``).

Shapes: ``past`` (B, N, D) or (B, N*D) standardised rows, oldest first; ``z`` (B, L) or (L,) the
model context (the coding's value + 2); ``seed`` (N, D) or (B, N, D); ``context`` one row per
new frame (T, L) or (B, T, L).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol, Self

import numpy as np

from affectmotion.affect import ContextCoding
from affectmotion.model.backend import Array, Backend


@dataclass
class CDResult:
    """Output of one CD-k pass on a batch."""

    stats: dict[str, Array]  # positive minus negative statistics, summed over the batch
    v_neg: Array  # (B, D) the mean-field visibles at the end of the chain
    h_neg: Array  # (B, H) hidden probabilities at the end of the chain
    recon_error: float  # mean over batch and dims of (v - v_1)^2 after the first step


class Predictor(Protocol):
    """A model that predicts the next frame (deterministic models ignore ``rng``)."""

    kind: str

    @property
    def order(self) -> int: ...

    @property
    def n_visible(self) -> int | None: ...

    def predict_next(
        self, past: np.ndarray, z: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray: ...

    def generate(
        self, seed: np.ndarray, context: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray: ...


class ModelConfig(Protocol):
    """The sizes of a parameterised model (a frozen dataclass with ``to_dict``/``from_dict``)."""

    @property
    def n_visible(self) -> int: ...

    @property
    def n_context(self) -> int: ...

    @property
    def n_hidden(self) -> int: ...

    @property
    def order(self) -> int: ...

    def param_shapes(self) -> dict[str, tuple[int, ...]]: ...

    def to_dict(self) -> dict: ...


class SamplingKernel(Protocol):
    """The generation step of a model with fixed ``n_gibbs`` and ``init_noise``."""

    def step(self, past: np.ndarray, z: np.ndarray, noise: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One new frame per stream ``(B, D)`` float32: ``past`` (B, N*D) and ``z`` (B, L) C-ordered
        float32; ``noise`` (B, D) standard normal start noise; ``u`` (B, n_gibbs, H) the uniforms of
        the hidden samples (``h = P(h=1) > u``)."""
        ...


class ConditionalRBM(Predictor, Protocol):
    """A conditional RBM with Gaussian visibles, sampled by Gibbs steps and trained by CD-k;
    its ``predict_next`` (plain kernel) and ``generate`` also take ``n_gibbs`` (30) and
    ``init_noise`` (0.05)."""

    BIASES: tuple[str, ...]  # parameters without weight decay
    AUTOREGRESSIVE: tuple[str, ...]  # parameters with the slower learning rate
    xp: Backend
    params: dict[str, Array]
    n_visible: int
    n_hidden: int

    @property
    def config(self) -> ModelConfig: ...

    @classmethod
    def from_arrays(
        cls, config: ModelConfig, arrays: Mapping[str, np.ndarray], backend: Backend | None = None
    ) -> Self: ...

    def to_arrays(self) -> dict[str, np.ndarray]: ...

    def to(self, backend: Backend) -> Self: ...

    def weight_norms(self) -> dict[str, float]: ...

    def cd_statistics(
        self, v: Array, p: Array, z: Array, rng: np.random.Generator, k: int = 1
    ) -> CDResult: ...

    def sampling_kernel(
        self, n_gibbs: int, init_noise: float, fast: bool = True
    ) -> SamplingKernel: ...


class FrameData(Protocol):
    """Frames with N predecessors in their own clip: ``valid`` the usable target indices,
    ``batch(idx)`` -> (targets ``v`` (B, D), pasts ``p`` (B, N*D), contexts ``z`` (B, L))."""

    @property
    def order(self) -> int: ...

    @property
    def coding(self) -> ContextCoding: ...

    @property
    def valid(self) -> np.ndarray: ...

    @property
    def n_frames(self) -> int: ...

    @property
    def n_visible(self) -> int: ...

    def batch(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
