"""Training by contrastive divergence: minibatches, schedules, logging, checkpoints, resume.

Reference settings (Taylor's code): learning rate 1e-2 for Wv, Wh, Wy, Bp, Bh and the biases,
1e-3 for Ap, Av and R; weight decay 2e-4 on weights, none on biases; momentum 0 for 5 epochs,
then 0.9; minibatches of 100 frames, each with N real predecessors in its own clip, reshuffled
every epoch; Gaussian noise of std 1 added to the past. The update of every parameter is

    velocity = momentum * velocity + lr * (stats / batch - weight_decay * W)
    W        = W + velocity

A run is repeatable: every random number comes from one ``numpy.random.Generator``, and a
checkpoint stores its state with the momentum buffers, epoch, batch position and the epoch's
frame order, so a resumed run ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from affectmotion.atomic import append_text, atomic_write_text
from affectmotion.errors import ConfigError
from affectmotion.model.backend import Array
from affectmotion.model.checkpoint import Checkpoint, TrainState, save_checkpoint
from affectmotion.model.compiled import momentum_update, update_available
from affectmotion.model.gibbs import GibbsModel
from affectmotion.model.protocol import ConditionalRBM, Predictor
from affectmotion.training.config import TrainConfig
from affectmotion.training.dataset import TrainingSet


def _rows(x: np.ndarray) -> np.ndarray:
    """A parameter-shaped array as 2-D (a bias vector as one row), a view."""
    return x.reshape(1, -1) if x.ndim == 1 else x


class TrainingDivergedError(RuntimeError):
    """Training produced NaN/inf or an exploding error (numerical divergence, not a user error:
    it shows a traceback); the last good state was kept."""

    def __init__(self, epoch: int, reason: str, checkpoint: Path | None) -> None:
        self.epoch = epoch
        self.reason = reason
        self.checkpoint = checkpoint
        kept = f"; the last good state is in {checkpoint}" if checkpoint else ""
        super().__init__(f"training diverged in epoch {epoch}: {reason}{kept}")


@dataclass
class TrainResult:
    model: ConditionalRBM
    history: list[dict]
    epochs_done: int
    checkpoint: Path | None


def training_past(past: np.ndarray, cfg: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    """A batch's flattened past ``(B, N*D)`` as training sees it (in place): the noise on the
    past (nothing drawn when it is 0)."""
    if cfg.past_noise_std:
        noise = rng.standard_normal(past.shape, dtype=np.float32)
        if cfg.past_noise_std != 1.0:
            noise *= np.float32(cfg.past_noise_std)
        past += noise
    return past


def training_context(
    z: np.ndarray, cfg: TrainConfig, rng: np.random.Generator, n_values: int | None = None
) -> np.ndarray:
    """A batch's contexts ``(B, L)`` as training sees them: ``context_noise_std`` of Gaussian
    noise on each window's first ``n_values`` columns, the affect values (default all; a
    constant unit after them stays 1). Nothing is drawn when the std is 0."""
    if not cfg.context_noise_std:
        return z
    k = z.shape[1] if n_values is None else int(n_values)
    noise = rng.standard_normal((len(z), k), dtype=np.float32)
    out = z.copy()
    out[:, :k] += np.float32(cfg.context_noise_std) * noise
    return out


def one_step_error(
    model: Predictor | ConditionalRBM,
    data: TrainingSet,
    idx: np.ndarray,
    rng: np.random.Generator,
    n_gibbs: int = TrainConfig.eval_gibbs,
    chunk: int = 2000,
) -> float:
    """Mean squared one-step prediction error per dimension (standardised units)."""
    total, count = 0.0, 0
    for s in range(0, len(idx), chunk):
        v, p, z = data.batch(idx[s : s + chunk])
        if isinstance(model, GibbsModel):  # a Gibbs sampler takes its number of steps
            pred = model.predict_next(p, z, rng, n_gibbs=n_gibbs)
        else:
            pred = model.predict_next(p, z, rng)
        total += float(np.sum((pred.astype(np.float64) - v) ** 2))
        count += v.size
    return total / max(count, 1)


def repeat_last_error(data: TrainingSet, idx: np.ndarray) -> float:
    v, p, _ = data.batch(idx)
    return float(np.mean((p[:, -data.n_visible :].astype(np.float64) - v) ** 2))


class Trainer:
    """CD-k training of an FCRBM (or the baseline CRBM) on a TrainingSet.

    ``template`` is the checkpoint written every ``checkpoint_every`` epochs to
    ``checkpoint_path`` (its model, history and training state are filled in); ``state``
    resumes a run (also one saved in the middle of an epoch)."""

    def __init__(
        self,
        model: ConditionalRBM,
        data: TrainingSet,
        config: TrainConfig,
        rng: np.random.Generator,
        *,
        heldout: TrainingSet | None = None,
        checkpoint_path: str | Path | None = None,
        template: Checkpoint | None = None,
        log_path: str | Path | None = None,
        state: TrainState | None = None,
        history: Sequence[dict] = (),
        progress: bool = True,
    ) -> None:
        if data.n_frames == 0:
            raise ConfigError(f"no training frame has {data.order} predecessors in its clip")
        if data.order != model.order or data.n_visible != model.n_visible:
            raise ValueError(
                f"data (order {data.order}, D={data.n_visible}) does not fit the model "
                f"(order {model.order}, D={model.n_visible})"
            )
        self.model = model
        self.xp = model.xp
        self.data = data
        self.config = config
        self.heldout = heldout if heldout is not None and heldout.n_frames else None
        self.checkpoint_path = Path(checkpoint_path) if checkpoint_path else None
        self.template = template
        self.log_path = Path(log_path) if log_path else None
        self.progress = progress
        self.history: list[dict] = [dict(h) for h in history]
        self.rng = rng
        self.epoch = 0
        self.batch = 0
        self.order: np.ndarray | None = None
        self.velocity = {k: self.xp.zeros(tuple(v.shape)) for k, v in model.params.items()}
        self.extra: dict = {"recon_sum": 0.0, "recon_frames": 0, "best_recon": None}
        if state is not None:
            self.epoch, self.batch, self.order = state.epoch, state.batch, state.order
            self.rng = state.make_rng()
            for k in self.velocity:
                self.velocity[k] = self.xp.asarray(state.velocity[k])
            self.extra.update(state.extra)
        self.history = [h for h in self.history if h.get("epoch", 0) <= self.epoch]
        self._saved_at: tuple[int, int] | None = (self.epoch, self.batch) if state else None
        self._snapshot = self._take_snapshot()
        self._compiled: bool | None = None  # the update compiled (see _update)
        self._eval_idx = self.heldout.eval_indices(config.eval_max_frames) if self.heldout else None
        self._repeat_last = (
            repeat_last_error(self.heldout, self._eval_idx) if self.heldout is not None else None
        )

    # -- state --------------------------------------------------------------------------------
    def learning_rate(self, name: str) -> float:
        c = self.config
        return c.lr_autoregressive if name in self.model.AUTOREGRESSIVE else c.lr

    def train_state(self) -> TrainState:
        return TrainState(
            epoch=self.epoch,
            batch=self.batch,
            rng_state=self.rng.bit_generator.state,
            velocity={k: np.array(self.xp.to_numpy(v)) for k, v in self.velocity.items()},
            order=None if self.order is None else self.order.copy(),
            extra=dict(self.extra),
            finished=self.epoch >= self.config.epochs,
        )

    def _take_snapshot(self) -> dict:
        return {
            "params": self.model.to_arrays(),
            "state": self.train_state(),
            "history": [dict(h) for h in self.history],
            "at": (self.epoch, self.batch),
        }

    def _checkpoint(
        self, model: ConditionalRBM, state: TrainState, history: list[dict]
    ) -> Checkpoint:
        base = self.template or Checkpoint(model=model, context=self.data.coding)
        meta = replace(base.meta, history=history)
        config = {**base.config, "train": self.config.to_dict()}
        return replace(base, model=model, train_state=state, meta=meta, config=config)

    def checkpoint(self) -> Checkpoint:
        """The template filled in with the current model, history and training state."""
        return self._checkpoint(self.model, self.train_state(), self.history)

    def save(self) -> Path | None:
        """Write the current state to the checkpoint path (atomically)."""
        if self.checkpoint_path is None:
            return None
        save_checkpoint(self.checkpoint_path, self.checkpoint())
        self._saved_at = (self.epoch, self.batch)
        return self.checkpoint_path

    def _save_snapshot(self) -> None:
        snap = self._snapshot
        if self.checkpoint_path is None or (self._saved_at and self._saved_at > snap["at"]):
            return  # a newer good checkpoint is already on disk
        model = type(self.model).from_arrays(self.model.config, snap["params"])
        save_checkpoint(
            self.checkpoint_path, self._checkpoint(model, snap["state"], snap["history"])
        )
        self._saved_at = snap["at"]

    # -- the loop -------------------------------------------------------------------------------
    def _update(self, stats: Mapping[str, Array], n: int, momentum: float) -> None:
        """``velocity = momentum * velocity + lr * (stats / n - wd * W); W += velocity``,
        in place, without temporaries (the statistics' arrays are reused as scratch, and with
        momentum 0 one becomes the velocity: the trainer owns them after ``cd_statistics``)."""
        wd = self.config.weight_decay
        xp = self.xp
        if self._compiled is None:  # numba's one-pass loop for NumPy float32, where installed
            numpy32 = xp.name == "numpy" and np.dtype(xp.dtype) == np.float32
            self._compiled = numpy32 and update_available()
        for name, W in self.model.params.items():
            lr = self.learning_rate(name)
            vel, s = self.velocity[name], stats[name]
            if self._compiled:
                c = -lr * wd if wd and name not in self.model.BIASES else 0.0
                momentum_update(_rows(W), _rows(vel), _rows(s), momentum, lr / n, c)
                continue
            if momentum:
                vel *= momentum
                xp.axpy(lr / n, s, vel, scratch=s)  # this batch's statistics are scratch now
            else:  # the first epochs: the velocity is this batch's step alone, in one pass
                s *= lr / n
                vel, s = s, vel  # the old velocity is the scratch now
                self.velocity[name] = vel
            if wd and name not in self.model.BIASES:
                xp.axpy(-lr * wd, W, vel, scratch=s)
            W += vel

    def _diverged(self, reason: str) -> TrainingDivergedError:
        self._save_snapshot()
        entry = {"epoch": self.epoch + 1, "diverged": reason}
        self._log(entry)
        return TrainingDivergedError(self.epoch + 1, reason, self.checkpoint_path)

    def _log(self, entry: dict) -> None:
        if self.log_path is None:
            return
        append_text(self.log_path, json.dumps(entry, allow_nan=True) + "\n")

    def _rewrite_log(self) -> None:
        if self.log_path is not None:
            text = "".join(json.dumps(h, allow_nan=True) + "\n" for h in self.history)
            atomic_write_text(self.log_path, text)

    def _evaluate(self) -> dict:
        cfg = self.config
        out: dict[str, float] = {}
        if self.heldout is None or not cfg.eval_every or (self.epoch + 1) % cfg.eval_every:
            return out
        rng = np.random.default_rng([cfg.eval_seed, self.epoch + 1])
        out["heldout_one_step"] = one_step_error(
            self.model, self.heldout, self._eval_idx, rng, n_gibbs=cfg.eval_gibbs
        )
        out["heldout_repeat_last"] = self._repeat_last
        return out

    def run(self) -> TrainResult:
        """Train until ``config.epochs`` epochs are done; returns the model and history."""
        cfg, data, xp = self.config, self.data, self.xp
        B = cfg.batch_size
        n_batches = math.ceil(data.n_frames / B)
        self._rewrite_log()
        bar = tqdm(
            total=max(cfg.epochs - self.epoch, 0) * n_batches,
            initial=0,
            unit="batch",
            desc="train",
            disable=not self.progress,
            dynamic_ncols=True,
        )
        try:
            while self.epoch < cfg.epochs:
                t0 = time.perf_counter() - float(self.extra.get("seconds", 0.0))
                if self.order is None:
                    self.order = data.epoch_order(self.rng, cfg.balance)
                    self.batch = 0
                    self.extra.update(recon_sum=0.0, recon_frames=0, seconds=0.0)
                momentum = cfg.momentum_at(self.epoch)
                if self.batch:
                    bar.update(self.batch)
                n_batches = math.ceil(len(self.order) / B)
                while self.batch < n_batches:
                    idx = self.order[self.batch * B : (self.batch + 1) * B]
                    v, p, z = data.batch(idx)
                    p = training_past(p, cfg, self.rng)
                    z = training_context(z, cfg, self.rng, data.coding.n_dims)
                    with np.errstate(over="ignore", invalid="ignore"):  # the guard checks
                        res = self.model.cd_statistics(
                            xp.asarray(v), xp.asarray(p), xp.asarray(z), self.rng, cfg.cd_steps
                        )
                    if not math.isfinite(res.recon_error):
                        raise self._diverged(f"reconstruction error {res.recon_error}")
                    with np.errstate(over="ignore", invalid="ignore"):
                        self._update(res.stats, len(idx), momentum)
                    self.batch += 1
                    self.extra["recon_sum"] += res.recon_error * len(idx)
                    self.extra["recon_frames"] += len(idx)
                    bar.update(1)
                self._end_epoch(t0, momentum, bar)
        finally:
            bar.close()
        if self.checkpoint_path is not None and self._saved_at != (self.epoch, self.batch):
            self.save()
        return TrainResult(self.model, self.history, self.epoch, self.checkpoint_path)

    def _end_epoch(self, t0: float, momentum: float, bar: tqdm) -> None:
        cfg = self.config
        recon = self.extra["recon_sum"] / max(self.extra["recon_frames"], 1)
        norms = self.model.weight_norms()
        finite = all(math.isfinite(x) for x in norms.values())
        entry: dict[str, Any] = {
            "epoch": self.epoch + 1,
            "recon_error": recon,
            "momentum": momentum,
            "frames": int(self.extra["recon_frames"]),
        }
        if finite:
            entry.update(self._evaluate())
        entry["weight_norms"] = norms
        entry["seconds"] = time.perf_counter() - t0
        best = self.extra.get("best_recon")
        if not finite:
            raise self._diverged("non-finite weights")
        if best is not None and recon > cfg.divergence_factor * best:
            raise self._diverged(
                f"reconstruction error {recon:.4g} exploded (best so far {best:.4g})"
            )
        self.extra["best_recon"] = recon if best is None else min(best, recon)
        self.history.append(entry)
        self._log(entry)
        self.epoch += 1
        self.batch = 0
        self.order = None
        self.extra.update(recon_sum=0.0, recon_frames=0, seconds=0.0)
        self._snapshot = self._take_snapshot()
        post = {"epoch": self.epoch, "recon": f"{recon:.4f}"}
        if "heldout_one_step" in entry:
            post["one_step"] = f"{entry['heldout_one_step']:.4f}"
        bar.set_postfix(post)
        every = cfg.checkpoint_every
        if every and self.epoch % every == 0:
            self.save()
