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
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from affectmotion.affect import ContextCoding
from affectmotion.atomic import atomic_write_text
from affectmotion.errors import AffectMotionError, ConfigError
from affectmotion.model.checkpoint import Checkpoint, SeedSet, TrainState, save_checkpoint


class TrainingDivergedError(AffectMotionError):
    """Training produced NaN/inf or an exploding error; the last good state was kept."""

    def __init__(self, epoch: int, reason: str, checkpoint: Path | None) -> None:
        self.epoch = epoch
        self.reason = reason
        self.checkpoint = checkpoint
        kept = f"; the last good state is in {checkpoint}" if checkpoint else ""
        super().__init__(f"training diverged in epoch {epoch}: {reason}{kept}")


# -- configuration ---------------------------------------------------------------------------
@dataclass
class TrainConfig:
    """Optimisation and bookkeeping settings (defaults: the reference settings)."""

    epochs: int = 2000
    batch_size: int = 100
    cd_steps: int = 1
    lr: float = 1e-2  # Wv, Wh, Wy, Bp, Bh, a, b
    lr_autoregressive: float = 1e-3  # Ap, Av, R
    weight_decay: float = 2e-4  # weights only
    initial_momentum: float = 0.0
    momentum: float = 0.9
    momentum_epochs: int = 5  # epochs at initial_momentum
    past_noise_std: float = 1.0
    # beyond the paper: Gaussian noise of this std added to each window's context (in affect
    # units), so the model also learns the states between the recorded levels (0: the paper's)
    context_noise_std: float = 0.0
    balance: bool = True  # every zone contributes equally to an epoch
    checkpoint_every: int = 10  # epochs (0: only at the end)
    checkpoint_every_batches: int = 0  # also mid-epoch (0: never)
    eval_every: int = 1  # held-out one-step error every this many epochs (0: never)
    eval_gibbs: int = 30
    eval_max_frames: int = 1000
    eval_seed: int = 20150921
    divergence_factor: float = 20.0  # epoch error above this times the best so far -> stop

    def __post_init__(self) -> None:
        if min(self.past_noise_std, self.context_noise_std) < 0:
            raise ConfigError(
                f"bad training settings: past_noise_std={self.past_noise_std}, "
                f"context_noise_std={self.context_noise_std} (both >= 0)"
            )
        if self.epochs < 0 or self.batch_size < 1 or self.cd_steps < 1:
            raise ConfigError(
                f"bad training settings: epochs={self.epochs}, batch_size={self.batch_size}, "
                f"cd_steps={self.cd_steps}"
            )

    def momentum_at(self, epoch: int) -> float:
        return self.initial_momentum if epoch < self.momentum_epochs else self.momentum

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "config") -> TrainConfig:
        names = {f.name for f in fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise ConfigError(f"{where}: unknown training setting(s) {', '.join(bad)}")
        return cls(**dict(d))


MODEL_KEYS = ("n_hidden", "n_factors", "order", "learn_R", "n_features", "context_constant")
DATA_KEYS = (
    "fps",
    "holdout",
    "context",
    "seeds_per_zone",
    "seed_balance",
    "vet_seconds",
    "phases",
    "time_scales",
)


@dataclass
class RunConfig:
    """A TOML config file: ``[model]`` sizes, ``[train]`` TrainConfig, ``[data]`` options."""

    model: dict = field(default_factory=dict)
    train: TrainConfig = field(default_factory=TrainConfig)
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"model": dict(self.model), "train": self.train.to_dict(), "data": dict(self.data)}


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped with the package: ``paper`` or ``small``."""
    ref = resources.files("affectmotion").joinpath("configs", f"{name}.toml")
    return Path(str(ref))


def load_config(path: str | Path) -> RunConfig:
    """Read a TOML config; ``paper`` / ``small`` name the built-in ones."""
    p = Path(path)
    if not p.suffix and not p.exists():
        p = builtin_config_path(str(path))
    try:
        d = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: no such config file") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    bad = sorted(set(d) - {"model", "train", "data"})
    if bad:
        raise ConfigError(f"{p}: unknown section(s) {', '.join(bad)} (expected model, train, data)")
    model = dict(d.get("model", {}))
    bad = sorted(set(model) - set(MODEL_KEYS))
    if bad:
        raise ConfigError(f"{p}: unknown [model] key(s) {', '.join(bad)}")
    data = dict(d.get("data", {}))
    bad = sorted(set(data) - set(DATA_KEYS))
    if bad:
        raise ConfigError(f"{p}: unknown [data] key(s) {', '.join(bad)}")
    vet = data.get("vet_seconds", 0.0)
    if isinstance(vet, bool) or not isinstance(vet, (int, float)) or vet < 0:
        raise ConfigError(f"{p}: [data] vet_seconds must be seconds >= 0, got {vet!r}")
    balance = data.get("seed_balance", "")
    if not isinstance(balance, str):
        raise ConfigError(f"{p}: [data] seed_balance must be a clip label name, got {balance!r}")
    try:
        train = TrainConfig.from_dict(d.get("train", {}), where=f"{p} [train]")
    except TypeError as exc:
        raise ConfigError(f"{p}: {exc}") from exc
    return RunConfig(model=model, train=train, data=data)


# -- data ------------------------------------------------------------------------------------
class TrainingSet:
    """Clips of standardised rows with their context, indexed by frames that have N
    predecessors in their own clip.

    ``rows`` (T, D) float32 all clips end to end, ``z`` (T, L) float32 the model context of
    every frame (the coding's offset applied), ``starts`` (n_clips + 1) clip boundaries,
    ``valid`` the row indices usable as targets, ``frame_zone`` the zone index of each."""

    def __init__(
        self,
        rows: np.ndarray,
        z: np.ndarray,
        starts: np.ndarray,
        names: Sequence[str],
        zones: Sequence[str | None],
        order: int,
        coding: ContextCoding,
    ) -> None:
        self.rows = np.ascontiguousarray(rows, dtype=np.float32)
        self.z = np.ascontiguousarray(z, dtype=np.float32)
        self.starts = np.asarray(starts, dtype=np.int64)
        self.names = list(names)
        self.zones = [None if zn is None else str(zn) for zn in zones]
        self.order = int(order)
        self.coding = coding
        if self.rows.ndim != 2 or self.z.shape != (len(self.rows), coding.n_inputs):
            raise ValueError("rows must be (T, D) and z (T, L)")
        valid, clip_of = [], []
        for i in range(len(self.names)):
            s, e = int(self.starts[i]), int(self.starts[i + 1])
            if e - s > self.order:
                valid.append(np.arange(s + self.order, e))
                clip_of.append(np.full(e - s - self.order, i))
        self.valid = np.concatenate(valid) if valid else np.zeros(0, dtype=np.int64)
        self.clip_of = np.concatenate(clip_of) if clip_of else np.zeros(0, dtype=np.int64)
        self.zone_names = sorted({zn or "-" for zn in self.zones})
        zone_index = {zn: i for i, zn in enumerate(self.zone_names)}
        clip_zone = np.array([zone_index[zn or "-"] for zn in self.zones], dtype=np.int64)
        self.frame_zone = clip_zone[self.clip_of] if len(self.clip_of) else self.clip_of
        self._offsets = np.arange(-self.order, 0)

    @classmethod
    def from_clips(
        cls,
        clips: Sequence[tuple[np.ndarray, np.ndarray]],
        names: Sequence[str] | None = None,
        order: int = 6,
        zones: Sequence[str | None] | None = None,
        coding: ContextCoding | None = None,
    ) -> TrainingSet:
        """``clips``: (rows (F_i, D), context (L,) or (F_i, L)) with the context in PUBLIC
        values (valence, arousal in [-1, 1]); the coding adds its offset."""
        if not clips:
            raise ConfigError("no training clips")
        L = int(np.asarray(clips[0][1]).shape[-1])
        coding = coding or ContextCoding(names=tuple(f"c{i}" for i in range(L)))
        names = list(names) if names is not None else [f"clip{i}" for i in range(len(clips))]
        zones = list(zones) if zones is not None else [None] * len(clips)
        if not (len(names) == len(zones) == len(clips)):
            raise ValueError("one name and one zone per clip")
        rows, zs, starts = [], [], [0]
        D = None
        for (r, c), name in zip(clips, names, strict=True):
            r = np.asarray(r, dtype=np.float32)
            if r.ndim != 2 or (D is not None and r.shape[1] != D):
                raise ConfigError(f"clip {name}: rows of shape {r.shape}, expected (F, {D})")
            D = r.shape[1]
            c = np.asarray(c, dtype=np.float32)
            c = np.broadcast_to(c, (len(r), coding.n_dims)) if c.ndim == 1 else c
            if c.shape != (len(r), coding.n_dims):
                raise ConfigError(f"clip {name}: context of shape {c.shape} for {len(r)} frames")
            rows.append(r)
            zs.append(coding.encode(c))
            starts.append(starts[-1] + len(r))
        rows_all, z_all = np.concatenate(rows), np.concatenate(zs)
        return cls(rows_all, z_all, np.array(starts), names, zones, order, coding)

    @property
    def n_frames(self) -> int:
        return len(self.valid)

    @property
    def n_visible(self) -> int:
        return self.rows.shape[1]

    def clip_rows(self, i: int) -> np.ndarray:
        return self.rows[self.starts[i] : self.starts[i + 1]]

    def clip_z(self, i: int) -> np.ndarray:
        return self.z[self.starts[i] : self.starts[i + 1]]

    def batch(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Target rows ``v`` (B, D), pasts ``p`` (B, N*D, oldest first), contexts ``z`` (B, L)
        for row indices ``idx`` (from ``valid``). Only this batch's past is materialised."""
        idx = np.asarray(idx)
        p = self.rows[idx[:, None] + self._offsets].reshape(len(idx), -1)
        return self.rows[idx], p, self.z[idx]

    def epoch_order(self, rng: np.random.Generator, balance: bool = False) -> np.ndarray:
        """This epoch's target frames in random order (as many as there are valid frames).

        With ``balance`` every zone gets the same share: a zone with few frames is repeated
        (whole shuffled passes, then a partial one), a zone with many is subsampled."""
        n = len(self.valid)
        if not balance or len(self.zone_names) < 2:
            return self.valid[rng.permutation(n)]
        present = [g for g in range(len(self.zone_names)) if np.any(self.frame_zone == g)]
        share = n // len(present)
        parts = []
        for g in present:
            members = self.valid[self.frame_zone == g]
            reps = math.ceil(share / len(members))
            picks = np.concatenate([members[rng.permutation(len(members))] for _ in range(reps)])
            parts.append(picks[:share])
        out = np.concatenate(parts)
        return out[rng.permutation(len(out))]

    def zone_counts(self) -> dict[str, int]:
        return {zn: int(np.sum(self.frame_zone == g)) for g, zn in enumerate(self.zone_names)}

    def eval_indices(self, max_frames: int) -> np.ndarray:
        """Up to ``max_frames`` valid frames spread evenly (deterministic)."""
        if max_frames <= 0 or len(self.valid) <= max_frames:
            return self.valid
        pick = np.linspace(0, len(self.valid) - 1, max_frames).round().astype(np.int64)
        return self.valid[np.unique(pick)]

    def seed_windows(
        self, per_zone: int = 16, sets: Mapping[str, str | None] | None = None
    ) -> dict[str, SeedSet]:
        """Up to ``per_zone`` windows of N frames per zone, spread over that zone's clips.

        ``sets`` names each clip's recording set (an actor, a dataset): a zone's windows are
        then shared equally among its sets, each share spread over that set's clips, so a set
        with 2 takes seeds a zone as often as one with 24. Clips not named share one set;
        without ``sets`` the zone is one set."""
        out: dict[str, SeedSet] = {}
        N = self.order
        for zn in self.zone_names:
            clips = [i for i, z in enumerate(self.zones) if (z or "-") == zn]
            by_set: dict[str, list[int]] = {}
            for i in clips:
                key = (sets or {}).get(self.names[i])
                by_set.setdefault("" if key is None else str(key), []).append(i)
            groups = [by_set[k] for k in sorted(by_set)]
            chosen = []
            for g, members in enumerate(groups):  # the remainder to the first sets
                share = per_zone // len(groups) + (g < per_zone % len(groups))
                chosen += self._spread_windows(members, share)
            if not chosen:
                continue
            windows = np.stack([self.clip_rows(i)[s : s + N] for i, s in chosen])
            ctx = np.stack([self.coding.decode(self.clip_z(i)[s + N - 1]) for i, s in chosen])
            out[zn] = SeedSet(windows, ctx, [f"{self.names[i]}@{s}" for i, s in chosen])
        return out

    def _spread_windows(self, clips: list[int], n: int) -> list[tuple[int, int]]:
        """Up to ``n`` (clip, start) windows spread evenly over ``clips`` and within each."""
        N = self.order
        if n <= 0:
            return []
        cands = []
        for i in clips:
            length = int(self.starts[i + 1] - self.starts[i])
            if length >= N:
                k = max(1, math.ceil(n / len(clips)))
                for s in np.linspace(0, length - N, k).round().astype(int):
                    cands.append((i, int(s)))
        if not cands:
            return []
        pick = np.linspace(0, len(cands) - 1, min(n, len(cands))).round().astype(int)
        return [cands[j] for j in dict.fromkeys(pick.tolist())]


# -- training --------------------------------------------------------------------------------
@dataclass
class TrainResult:
    model: Any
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
    model: Any,
    data: TrainingSet,
    idx: np.ndarray,
    rng: np.random.Generator,
    n_gibbs: int = 30,
    chunk: int = 2000,
) -> float:
    """Mean squared one-step prediction error per dimension (standardised units)."""
    total, count = 0.0, 0
    for s in range(0, len(idx), chunk):
        v, p, z = data.batch(idx[s : s + chunk])
        if hasattr(model, "xp"):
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
    resumes a run; ``on_batch(trainer)`` is called after every update."""

    def __init__(
        self,
        model: Any,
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
        on_batch: Callable[[Trainer], None] | None = None,
    ) -> None:
        if data.n_frames == 0:
            raise ConfigError(f"no training frame has {data.order} predecessors in its clip")
        if data.order != model.order or data.n_visible != model.n_visible:
            raise ConfigError(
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
        self.on_batch = on_batch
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

    def _checkpoint(self, model: Any, state: TrainState, history: list[dict]) -> Checkpoint:
        base = self.template or Checkpoint(model=model, context=self.data.coding)
        meta = {**base.meta, "history": history}
        config = {**base.config, "train": self.config.to_dict()}
        return replace(base, model=model, train_state=state, meta=meta, config=config)

    def save(self) -> Path | None:
        """Write the current state to the checkpoint path (atomically)."""
        if self.checkpoint_path is None:
            return None
        save_checkpoint(
            self.checkpoint_path, self._checkpoint(self.model, self.train_state(), self.history)
        )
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
    def _update(self, stats: Mapping[str, Any], n: int, momentum: float) -> None:
        """``velocity = momentum * velocity + lr * (stats / n - wd * W); W += velocity``,
        in place, without temporaries (the statistics' arrays are reused as scratch)."""
        wd = self.config.weight_decay
        xp = self.xp
        for name, W in self.model.params.items():
            lr = self.learning_rate(name)
            vel, s = self.velocity[name], stats[name]
            vel *= momentum
            xp.axpy(lr / n, s, vel, scratch=s)  # this batch's statistics are scratch now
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
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(entry, allow_nan=True) + "\n")

    def _rewrite_log(self) -> None:
        if self.log_path is not None:
            text = "".join(json.dumps(h, allow_nan=True) + "\n" for h in self.history)
            atomic_write_text(self.log_path, text)

    def _evaluate(self) -> dict:
        cfg = self.config
        out: dict[str, Any] = {}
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
                    if self.on_batch is not None:
                        self.on_batch(self)
                    every = cfg.checkpoint_every_batches
                    if every and self.batch % every == 0 and self.batch < n_batches:
                        self.extra["seconds"] = time.perf_counter() - t0
                        self.save()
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
