"""The typed settings of a training run, and the only place their defaults live.

A run is configured by a TOML file (``paper`` and ``small`` are shipped, see
:func:`builtin_config_path`) with three sections, each a dataclass here:

- ``[model]`` :class:`ModelConfig`: the FCRBM's sizes and its context coding;
- ``[train]`` :class:`TrainConfig`: the optimisation (Taylor's reference settings by default:
  learning rate 1e-2, 1e-3 for the autoregressive weights, weight decay 2e-4, momentum 0 for 5
  epochs then 0.9, minibatches of 100 frames, unit noise on the past) and its bookkeeping;
- ``[data]`` :class:`DataConfig`: the clips, the held-out split and the seed windows.

A checkpoint stores ``RunConfig.to_dict()`` (and the seed) as its ``config``; a key a config
(or an older checkpoint) leaves out takes the default written here.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path

from affectmotion.errors import ConfigError
from affectmotion.model.fcrbm import FCRBMConfig

#: the config ``affectmotion train`` reads unless told otherwise
DEFAULT_CONFIG = "paper"
#: settings that once existed and are accepted (and ignored) at their old default value 0
RETIRED_TRAIN_KEYS = ("checkpoint_every_batches",)
#: the settings ``--resume`` may change; the rest must be the run's own
RESUMABLE = (("train", "epochs"), ("train", "checkpoint_every"), ("train", "eval_every"))


@dataclass(frozen=True)
class ModelConfig:
    """``[model]``: the FCRBM's sizes (the paper's by default) and its context coding."""

    n_hidden: int = 400  # H
    n_factors: int = 300  # F
    order: int = 6  # N past frames
    learn_R: bool = False  # y = z: the labels gate the factors directly
    n_features: int | None = None  # Fy with learn_R (default: the context size)
    # beyond the paper: a context unit fixed at 1, so the factor gates are affine in the affect
    context_constant: bool = False

    def __post_init__(self) -> None:
        sizes = {k: getattr(self, k) for k in ("n_hidden", "n_factors", "order")}
        if self.n_features is not None:
            sizes["n_features"] = self.n_features
        bad = [f"{k}={v!r}" for k, v in sizes.items() if not _is_int(v) or v < 1]
        if bad:
            raise ConfigError(f"[model] sizes must be integers >= 1, got {', '.join(bad)}")
        for key in ("learn_R", "context_constant"):
            value = getattr(self, key)
            if not isinstance(value, bool):
                raise ConfigError(f"[model] {key} must be true or false, got {value!r}")

    def fcrbm(self, n_visible: int, n_context: int) -> FCRBMConfig:
        """The FCRBM of these sizes for ``n_visible`` row dimensions and ``n_context`` inputs."""
        return FCRBMConfig(
            n_visible=n_visible,
            n_context=n_context,
            n_hidden=self.n_hidden,
            n_factors=self.n_factors,
            order=self.order,
            learn_R=self.learn_R,
            n_features=self.n_features,
        )


@dataclass
class TrainConfig:
    """``[train]``: optimisation and bookkeeping settings (defaults: the reference settings)."""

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
        d = dict(d)
        for key in RETIRED_TRAIN_KEYS:
            if d.pop(key, 0):
                raise ConfigError(f"{where}: {key} is no longer a training setting")
        _refuse_unknown(cls, d, f"{where}: unknown training setting(s)")
        try:
            return cls(**d)
        except (ConfigError, TypeError) as exc:
            raise ConfigError(f"{where}: {exc}") from exc


@dataclass(frozen=True)
class DataConfig:
    """``[data]``: which clips a run trains on, what it holds out, its seed windows."""

    fps: float = 30.0  # the corpus is resampled to this rate
    # a clip recorded at k times ``fps`` gives k training clips, one per start frame
    phases: bool = False
    # held-out clips: ("auto",), ("none",) or clip-name/group patterns
    holdout: tuple[str, ...] = ("auto",)
    context: tuple[str, ...] = ("valence", "arousal")  # "tempo" adds each clip's walking speed
    # beyond the paper: a copy of every clip played at each of these rates is trained on too
    time_scales: tuple[float, ...] = ()
    seeds_per_zone: int = 16
    seed_balance: str = ""  # a clip label whose values share each zone's seed windows equally
    # seed windows kept if the trained model walks on from them for this long (0: keep all)
    vet_seconds: float = 10.0

    def __post_init__(self) -> None:
        vet = self.vet_seconds
        if isinstance(vet, bool) or not isinstance(vet, int | float) or vet < 0:
            raise ConfigError(f"[data] vet_seconds must be seconds >= 0, got {vet!r}")
        if not isinstance(self.seed_balance, str):
            raise ConfigError(
                f"[data] seed_balance must be a clip label name, got {self.seed_balance!r}"
            )

    def to_dict(self) -> dict:
        d = asdict(self)
        for key in ("holdout", "context", "time_scales"):
            d[key] = list(d[key])
        return d

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "config") -> DataConfig:
        _refuse_unknown(cls, d, f"{where}: unknown [data] key(s)")
        d = dict(d)
        try:
            for key, kind in (("fps", float), ("seeds_per_zone", int)):
                if key in d:
                    d[key] = kind(d[key])
            for key, kind in (("holdout", str), ("context", str), ("time_scales", float)):
                if isinstance(d.get(key), str):
                    raise ConfigError(f"[data] {key} must be a list, got {d[key]!r}")
                if key in d:
                    d[key] = tuple(kind(x) for x in d[key])
            return cls(**d)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from exc
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: bad [data] value: {exc}") from exc


@dataclass(frozen=True)
class RunConfig:
    """A whole run: ``[model]``, ``[train]`` and ``[data]``."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    data: DataConfig = field(default_factory=DataConfig)

    def to_dict(self) -> dict:
        model, train, data = asdict(self.model), self.train.to_dict(), self.data.to_dict()
        return {"model": model, "train": train, "data": data}

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "config") -> RunConfig:
        """The sections of a TOML file or of a checkpoint's ``config`` (other keys refused)."""
        bad = sorted(set(d) - set(SECTIONS))
        if bad:
            raise ConfigError(
                f"{where}: unknown section(s) {', '.join(bad)} (expected model, train, data)"
            )
        model = dict(d.get("model", {}))
        _refuse_unknown(ModelConfig, model, f"{where}: unknown [model] key(s)")
        try:
            model_config = ModelConfig(**model)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from exc
        return cls(
            model=model_config,
            train=TrainConfig.from_dict(d.get("train", {}), where=f"{where} [train]"),
            data=DataConfig.from_dict(d.get("data", {}), where=where),
        )

    def with_overrides(self, overrides: Mapping[tuple[str, str], object]) -> RunConfig:
        """This config with ``{(section, key): value}`` replaced (e.g. from command-line flags)."""
        sections = self.to_dict()
        for (section, key), value in overrides.items():
            sections[section][key] = value
        return RunConfig.from_dict(sections, where="settings")

    def resumed(self, overrides: Mapping[tuple[str, str], object]) -> RunConfig:
        """This (stored) run's config with the :data:`RESUMABLE` ones of ``overrides``; any
        other override must repeat the run's own value (ConfigError otherwise)."""
        for (section, key), value in overrides.items():
            if (section, key) in RESUMABLE:
                continue
            new = getattr(getattr(self.with_overrides({(section, key): value}), section), key)
            old = getattr(getattr(self, section), key)
            if new != old:
                shown = list(old) if isinstance(old, tuple) else old
                raise ConfigError(
                    f"--resume: {key}={value!r} differs from the run being resumed "
                    f"({key}={shown!r})"
                )
        return self.with_overrides({k: v for k, v in overrides.items() if k in RESUMABLE})


SECTIONS = ("model", "train", "data")


def _is_int(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _refuse_unknown(cls: type, d: Mapping, message: str) -> None:
    bad = sorted(set(d) - {f.name for f in fields(cls)})
    if bad:
        raise ConfigError(f"{message} {', '.join(bad)}")


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped with the package: ``paper`` or ``small``."""
    ref = resources.files("affectmotion").joinpath("configs", f"{name}.toml")
    return Path(str(ref))


def builtin_config_names() -> list[str]:
    """The names of the configs shipped with the package (``paper``, ``small``)."""
    folder = resources.files("affectmotion").joinpath("configs")
    return sorted(f.name[: -len(".toml")] for f in folder.iterdir() if f.name.endswith(".toml"))


def load_config(path: str | Path) -> RunConfig:
    """Read a TOML config. A built-in config's bare name (``paper``, ``small``) always names
    the built-in one, whatever the current folder holds under that name (a folder, a file: the
    README's ``reproduce paper --out paper/`` makes one); ``./paper`` or ``paper.toml`` names a
    file. Another name without a suffix that is not a file is looked up among the built-ins."""
    p = Path(path)
    names = builtin_config_names()
    builtin = str(path) in names or (not p.suffix and not p.is_file())
    if builtin:
        p = builtin_config_path(str(path))
    try:
        d = tomllib.loads(p.read_text(encoding="utf-8"))
    except (FileNotFoundError, IsADirectoryError) as exc:
        known = f"; the built-in configs are {', '.join(names)}" if builtin else ""
        raise ConfigError(f"{path}: no such config file{known}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a TOML text file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    return RunConfig.from_dict(d, where=str(p))


def stored_config(config: Mapping, where: str) -> RunConfig:
    """The RunConfig a checkpoint's ``config`` records (its ``seed`` left out)."""
    return RunConfig.from_dict({k: v for k, v in config.items() if k in SECTIONS}, where=where)


__all__ = [
    "DEFAULT_CONFIG",
    "RESUMABLE",
    "SECTIONS",
    "DataConfig",
    "ModelConfig",
    "RunConfig",
    "TrainConfig",
    "builtin_config_names",
    "builtin_config_path",
    "load_config",
    "stored_config",
]
