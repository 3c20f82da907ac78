"""Training the MLP baseline (:class:`~affectmotion.model.mlp.MLP`, issue 24) with PyTorch on
the CPU: MSE on the next frame, Adam with a cosine-decayed learning rate, Gaussian noise on the
past and the affect inputs, the affect zones sampled equally.

Every random number (initial weights, batches, input noise) comes from the NumPy generator
passed in, and torch runs on ``threads`` CPU threads (1 by default), so the same seed gives the
same weights. PyTorch is imported only when training starts.

:func:`train_mlp_baseline` trains it on a checkpoint's own training clips in its representation
(as :func:`~affectmotion.training.pipeline.train_crbm_baseline` does for the CRBM) and returns a
checkpoint sharing the model's seeds (``affectmotion evaluate --baselines mlp``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from affectmotion.corpus.clip import Clip
from affectmotion.errors import ConfigError
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.model.mlp import MLP, MLPConfig
from affectmotion.training.dataset import TrainingSet, checkpoint_training_set, clips_set


@dataclass(frozen=True)
class MLPTrainConfig:
    """The MLP's training settings (issue 24's recipe by default)."""

    steps: int = 16000
    batch_size: int = 256
    learning_rate: float = 1e-3  # Adam, cosine-decayed to 0 over ``steps``
    past_noise: float = 0.5  # std of the Gaussian noise on the (standardised) past inputs
    context_noise: float = 0.3  # std of the noise on the affect values (not the constant unit)
    width: int = 512
    depth: int = 2
    threads: int = 1
    log_every: int = 500

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "width", "depth", "threads", "log_every"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"MLP training: {name} must be >= 1, got {getattr(self, name)}")
        for name in ("learning_rate", "past_noise", "context_noise"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"MLP training: {name} must be >= 0, got {value}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def zone_balanced_sampler(data: TrainingSet) -> Callable[[np.random.Generator, int], np.ndarray]:
    """A function ``(rng, B)`` -> B target frames of ``data``: a zone drawn uniformly among the
    zones with frames, then a frame uniformly within it."""
    order = np.argsort(data.frame_zone, kind="stable")
    by_zone = data.valid[order]
    counts = np.bincount(data.frame_zone, minlength=len(data.zone_names))
    present = np.flatnonzero(counts)
    if len(present) == 0:
        raise ConfigError("the MLP baseline has no training frame (clips too short?)")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[present]
    sizes = counts[present]

    def draw(rng: np.random.Generator, batch: int) -> np.ndarray:
        g = rng.integers(len(present), size=batch)
        pos = starts[g] + np.minimum((rng.random(batch) * sizes[g]).astype(np.int64), sizes[g] - 1)
        return by_zone[pos]

    return draw


def one_step_mse(
    predict: Callable[[np.ndarray, np.ndarray], np.ndarray],
    data: TrainingSet,
    chunk: int = 4096,
) -> float:
    """Mean squared error of ``predict(past, z)`` against every target frame of ``data`` (in
    standardised row units, averaged over frames and dimensions)."""
    total, n = 0.0, 0
    for s in range(0, data.n_frames, chunk):
        v, p, z = data.batch(data.valid[s : s + chunk])
        d = np.asarray(predict(p, z), dtype=np.float64) - v
        total += float(np.sum(d * d))
        n += d.size
    return total / max(n, 1)


def train_mlp(
    data: TrainingSet,
    rng: np.random.Generator,
    config: MLPTrainConfig | None = None,
    progress: bool = False,
) -> tuple[MLP, list[dict]]:
    """An MLP trained on ``data`` by ``config``; returns it with its log (one dict per
    ``log_every`` steps: step, mean training loss since the last entry, learning rate)."""
    import torch  # the training backend only; the model package never imports it

    cfg = config or MLPTrainConfig()
    n_dims = data.coding.n_dims
    mcfg = MLPConfig(
        n_visible=data.n_visible,
        n_context=data.coding.n_inputs,
        width=int(cfg.width),
        depth=int(cfg.depth),
        order=data.order,
    )
    model = MLP.init(mcfg, rng)
    draw = zone_balanced_sampler(data)
    threads = torch.get_num_threads()
    torch.set_num_threads(int(cfg.threads))
    try:
        names = list(mcfg.param_shapes())
        params = [torch.tensor(model.params[k], requires_grad=True) for k in names]
        opt = torch.optim.Adam(params, lr=cfg.learning_rate)
        log: list[dict] = []
        running, count = 0.0, 0
        bar = tqdm(range(cfg.steps), "train mlp", unit="step", disable=not progress)
        for step in bar:
            lr = cfg.learning_rate * 0.5 * (1.0 + math.cos(math.pi * step / cfg.steps))
            for group in opt.param_groups:
                group["lr"] = lr
            v, p, z = data.batch(draw(rng, cfg.batch_size))
            p = p + np.float32(cfg.past_noise) * rng.standard_normal(p.shape, dtype=np.float32)
            z = z.copy()
            z[:, :n_dims] += np.float32(cfg.context_noise) * rng.standard_normal(
                (len(z), n_dims), dtype=np.float32
            )
            h = torch.cat([torch.from_numpy(p), torch.from_numpy(z)], 1)
            for i in range(0, 2 * cfg.depth, 2):
                h = torch.nn.functional.gelu(h @ params[i] + params[i + 1], approximate="tanh")
            out = h @ params[-2] + params[-1]
            loss = torch.mean((out - torch.from_numpy(v)) ** 2)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            running += float(loss.detach())
            count += 1
            if (step + 1) % cfg.log_every == 0 or step + 1 == cfg.steps:
                log.append({"step": step + 1, "loss": running / count, "lr": lr})
                bar.set_postfix(loss=f"{running / count:.4f}")
                running, count = 0.0, 0
        trained = {k: t.detach().numpy().copy() for k, t in zip(names, params, strict=True)}
    finally:
        torch.set_num_threads(threads)
    return MLP(mcfg, trained), log


def heldout_set(checkpoint: Checkpoint, clips: Sequence[Clip]) -> TrainingSet | None:
    """The TrainingSet of a checkpoint's held-out clips among ``clips``, in its representation,
    coding and order (None when it names none or none of them is there)."""
    names = set(checkpoint.meta.heldout_clips)
    return clips_set(checkpoint, [c for c in clips if c.name in names])


def train_mlp_baseline(
    checkpoint: Checkpoint,
    clips: Sequence[Clip],
    rng: np.random.Generator,
    steps: int = 16000,
    config: MLPTrainConfig | None = None,
    progress: bool = False,
) -> Checkpoint:
    """The MLP baseline trained on ``checkpoint``'s training clips among ``clips`` with its
    representation, order and context coding (``steps`` steps of ``config``, default the
    issue's recipe), as a checkpoint sharing the model's seeds. The record
    (``meta.extra["mlp_training"]``) holds the settings, the log, the seconds taken and the
    one-step MSE on the checkpoint's held-out clips where ``clips`` has them."""
    cfg = dataclasses.replace(config or MLPTrainConfig(), steps=int(steps))
    data = checkpoint_training_set(checkpoint, clips)
    t0 = time.perf_counter()
    model, log = train_mlp(data, rng, cfg, progress)
    record: dict = {
        "settings": cfg.to_dict(),
        "log": log,
        "seconds": round(time.perf_counter() - t0, 1),
        "train_mse": one_step_mse(model.mean, data),
    }
    held = heldout_set(checkpoint, clips)
    if held is not None:
        record["heldout_mse"] = one_step_mse(model.mean, held)
    meta = dataclasses.replace(
        checkpoint.meta,
        baseline="mlp",
        epochs=None,
        history=[],
        extra={**checkpoint.meta.extra, "mlp_training": record},
    )
    return dataclasses.replace(
        checkpoint, model=model, config={**checkpoint.config, "mlp": cfg.to_dict()}, meta=meta,
        train_state=None,
    )  # fmt: skip
