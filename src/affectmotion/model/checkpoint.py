"""One-file checkpoints: an ``.npz`` archive of arrays plus JSON metadata, no pickles.

A checkpoint holds everything needed to generate without the training data: the model weights,
the fitted representation (its ``to_state()`` arrays and metadata, which include the skeleton),
seed windows for every zone of the training data, the context coding, the training config and
history, and, while training, the state needed to resume (momentum buffers, RNG state, epoch and
batch position, the current epoch's frame order).

Layout of the archive: ``__meta__`` (UTF-8 JSON as uint8), ``model/<param>``,
``repr/<name>``, ``seed/<i>/windows`` and ``seed/<i>/context``, ``train/velocity/<param>``,
``train/order``. Loading uses ``np.load(allow_pickle=False)``.
"""

from __future__ import annotations

import importlib
import io
import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from affectmotion.affect import ContextCoding
from affectmotion.atomic import atomic_write_bytes
from affectmotion.errors import CheckpointError
from affectmotion.mocap.skeleton import Skeleton
from affectmotion.model.backend import Backend
from affectmotion.model.crbm import CRBM, CRBMConfig
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.model.mlp import MLP, MLPConfig
from affectmotion.model.protocol import ConditionalRBM
from affectmotion.representation.base import Representation

FORMAT = "affectmotion-checkpoint"
FORMAT_VERSION = 1


#: the frame rate assumed for rows without a fitted representation
DEFAULT_ROW_FPS = 30.0


@dataclass
class SeedSet:
    """Seed windows of one zone: ``windows`` (n, N, D) float32 standardised rows, ``context``
    (n, L) their public context values, ``sources`` where each came from ("clip@frame")."""

    windows: np.ndarray
    context: np.ndarray
    sources: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.windows = np.asarray(self.windows, dtype=np.float32)
        self.context = np.asarray(self.context, dtype=np.float32)
        if self.windows.ndim != 3 or self.context.ndim != 2:
            raise ValueError("SeedSet needs windows (n, N, D) and context (n, L)")
        if len(self.windows) != len(self.context):
            raise ValueError("SeedSet: one context row per window")

    def __len__(self) -> int:
        return len(self.windows)


@dataclass
class TrainState:
    """Where a training run stands, enough to continue it bit for bit.

    ``epoch`` epochs are complete and ``batch`` batches of the next one are done (with ``order``
    its frame order, None at an epoch boundary); ``rng_state`` is the generator's
    ``bit_generator.state``; ``velocity`` the momentum buffers; ``extra`` small JSON values
    (running sums of the current epoch, best error so far)."""

    epoch: int
    batch: int
    rng_state: dict
    velocity: dict[str, np.ndarray]
    order: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    finished: bool = False

    def make_rng(self) -> np.random.Generator:
        return rng_from_state(self.rng_state)


def rng_from_state(state: Mapping) -> np.random.Generator:
    """A Generator restored from ``bit_generator.state`` (only NumPy's own bit generators)."""
    name = state.get("bit_generator")
    if name not in ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937"):
        raise CheckpointError(f"unknown random generator {name!r} in training state")
    bitgen = getattr(np.random, name)()
    bitgen.state = dict(state)
    return np.random.Generator(bitgen)


@dataclass
class CheckpointMeta:
    """What a checkpoint records about its training, beside the weights and the config.

    ``corpus`` the corpus name or manifest it was trained on (None for a list of clips);
    ``train_clips``/``heldout_clips``/``unlabelled_clips`` clip names; ``zone_frames`` training
    frames per zone; ``tempo_scale`` the tempo label's scale (:class:`~affectmotion.corpus.tempo.
    TempoScale` as a dict) of a tempo model; ``history`` one dict per epoch; ``seed_vetting``
    what vetting kept and dropped; ``heldout_zone`` the zone a leave-one-zone-out model never
    saw; ``baseline``/``epochs`` what a baseline model is; ``extra`` keys this version does not
    know (kept as they were when the file is written again)."""

    corpus: str | None = None
    train_clips: list[str] = field(default_factory=list)
    heldout_clips: list[str] = field(default_factory=list)
    unlabelled_clips: list[str] = field(default_factory=list)
    zone_frames: dict[str, int] = field(default_factory=dict)
    tempo_scale: dict[str, float] | None = None
    prepare_seconds: float | None = None
    history: list[dict] = field(default_factory=list)
    seed_vetting: dict | None = None
    heldout_zone: str | None = None
    baseline: str | None = None
    epochs: int | None = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON record: every field that is set, then the unknown keys."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        return {**{k: v for k, v in d.items() if v is not None}, **self.extra}

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "checkpoint") -> CheckpointMeta:
        known = {f.name for f in fields(cls)} - {"extra"}
        if not isinstance(d, Mapping):
            raise CheckpointError(f"{where}: damaged meta record (not a JSON object)")
        values = {k: v for k, v in d.items() if k in known}
        return cls(**values, extra={k: v for k, v in d.items() if k not in known})


@dataclass
class Checkpoint:
    """A trained (or training) model with everything generation needs.

    ``model`` is an FCRBM (or a baseline CRBM); ``representation`` the fitted transform between
    motions and rows (None for models trained on bare rows); ``seeds`` maps zone -> SeedSet;
    ``context`` the coding of the context; ``config`` the training run's settings as recorded
    (``training.config.stored_config`` reads them back typed); ``meta`` what the run recorded
    (:class:`CheckpointMeta`)."""

    model: ConditionalRBM
    representation: Representation | None = None
    seeds: dict[str, SeedSet] = field(default_factory=dict)
    context: ContextCoding = field(default_factory=ContextCoding)
    config: dict = field(default_factory=dict)
    meta: CheckpointMeta = field(default_factory=CheckpointMeta)
    train_state: TrainState | None = None

    @property
    def history(self) -> list[dict]:
        return list(self.meta.history)

    @property
    def skeleton(self) -> Skeleton | None:
        """The BVH skeleton generation writes (None for a point or row model)."""
        return getattr(self.representation, "skeleton_", None)

    @property
    def fps(self) -> float:
        """The frame rate of the model's rows (30 for a row model without a representation)."""
        return float(getattr(self.representation, "fps_", DEFAULT_ROW_FPS))

    def encode_context(self, values: np.ndarray | list[float]) -> np.ndarray:
        """Public context values (valence, arousal, ...) -> model input z."""
        return self.context.encode(values)


# -- models ----------------------------------------------------------------------------------
def _model_classes(
    kind: str,
) -> tuple[
    type[FCRBM] | type[CRBM] | type[MLP], type[FCRBMConfig] | type[CRBMConfig] | type[MLPConfig]
]:
    """The model and config classes of a checkpoint's model kind ("fcrbm", "crbm", "mlp")."""
    if kind == "fcrbm":
        return FCRBM, FCRBMConfig
    if kind == "crbm":
        return CRBM, CRBMConfig
    if kind == "mlp":
        return MLP, MLPConfig
    raise CheckpointError(f"unknown model kind {kind!r}")


def _class_path(obj: Any) -> str:
    return f"{type(obj).__module__}:{type(obj).__qualname__}"


def _load_class(path: str, where: str) -> type:
    module, _, qual = path.partition(":")
    if not module.startswith("affectmotion.") or not qual:
        raise CheckpointError(f"{where}: refusing to load class {path!r} (not affectmotion's)")
    try:
        obj: Any = importlib.import_module(module)
        for part in qual.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise CheckpointError(f"{where}: cannot find class {path!r}: {exc}") from exc
    return obj


def _json_default(x: Any) -> Any:
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON-able: {type(x).__name__}")


# -- save ------------------------------------------------------------------------------------
def checkpoint_bytes(ckpt: Checkpoint) -> bytes:
    """The archive as bytes (what :func:`save_checkpoint` writes)."""
    arrays: dict[str, np.ndarray] = {}
    model = ckpt.model
    for k, v in model.to_arrays().items():
        arrays[f"model/{k}"] = v
    meta: dict[str, Any] = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "model": {"kind": model.kind, "config": model.config.to_dict()},
        "context": ckpt.context.to_dict(),
        "config": ckpt.config,
        "meta": ckpt.meta.to_dict(),
        "representation": None,
        "seeds": [],
        "train_state": None,
    }
    if ckpt.representation is not None:
        r_arrays, r_meta = ckpt.representation.to_state()
        for k, v in r_arrays.items():
            arrays[f"repr/{k}"] = np.asarray(v)
        meta["representation"] = {"class": _class_path(ckpt.representation), "meta": r_meta}
    for i, (zone, s) in enumerate(sorted(ckpt.seeds.items())):
        arrays[f"seed/{i}/windows"] = s.windows
        arrays[f"seed/{i}/context"] = s.context
        meta["seeds"].append({"zone": zone, "sources": list(s.sources)})
    ts = ckpt.train_state
    if ts is not None:
        for k, v in ts.velocity.items():
            arrays[f"train/velocity/{k}"] = np.asarray(v, dtype=np.float32)
        if ts.order is not None:
            arrays["train/order"] = np.asarray(ts.order, dtype=np.int64)
        meta["train_state"] = {
            "epoch": int(ts.epoch),
            "batch": int(ts.batch),
            "rng_state": ts.rng_state,
            "extra": ts.extra,
            "finished": bool(ts.finished),
            "has_order": ts.order is not None,
        }
    text = json.dumps(meta, default=_json_default, allow_nan=True)
    arrays["__meta__"] = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def save_checkpoint(path: str | Path, ckpt: Checkpoint) -> Path:
    """Write ``ckpt`` to ``path`` atomically (temporary file, then rename)."""
    path = Path(path)
    atomic_write_bytes(path, checkpoint_bytes(ckpt))
    return path


# -- load ------------------------------------------------------------------------------------
def read_checkpoint_meta(path: str | Path) -> tuple[dict, dict[str, np.ndarray]]:
    """The checked metadata and raw arrays of a checkpoint file (CheckpointError otherwise)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        f = np.load(path, allow_pickle=False)
        if not isinstance(f, np.lib.npyio.NpzFile):
            raise CheckpointError(f"{path}: not an affectmotion checkpoint (a bare .npy array)")
        with f:
            arrays = {k: f[k] for k in f.files}
    except CheckpointError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise CheckpointError(
            f"{path}: not an affectmotion checkpoint (not a readable npz archive: {exc})"
        ) from exc
    raw = arrays.pop("__meta__", None)
    if raw is None or raw.dtype != np.uint8:
        raise CheckpointError(f"{path}: not an affectmotion checkpoint (no __meta__ record)")
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: checkpoint metadata is not valid JSON: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an affectmotion checkpoint (format is not {FORMAT})")
    if meta.get("version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {meta.get('version')!r}; this affectmotion "
            f"reads version {FORMAT_VERSION}"
        )
    return meta, arrays


def load_checkpoint(path: str | Path, backend: Backend | None = None) -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint`; the model lives on ``backend``
    (NumPy by default). Raises CheckpointError naming the file if it is not one of ours."""
    path = Path(path)
    meta, arrays = read_checkpoint_meta(path)
    try:
        kind = meta["model"]["kind"]
        model_cls, config_cls = _model_classes(kind)
        config = config_cls.from_dict(meta["model"]["config"])
        params = {k[len("model/") :]: v for k, v in arrays.items() if k.startswith("model/")}
        model = model_cls.from_arrays(config, params, backend)
    except CheckpointError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: damaged model record: {exc}") from exc

    representation = None
    rmeta = meta.get("representation")
    if rmeta is not None:
        cls = _load_class(rmeta["class"], str(path))
        r_arrays = {k[len("repr/") :]: v for k, v in arrays.items() if k.startswith("repr/")}
        try:
            representation = cls.from_state(r_arrays, rmeta["meta"])
        except Exception as exc:  # a foreign or damaged state: say which file
            raise CheckpointError(f"{path}: cannot restore the representation: {exc}") from exc

    seeds = {}
    for i, s in enumerate(meta.get("seeds", [])):
        try:
            seeds[s["zone"]] = SeedSet(
                arrays[f"seed/{i}/windows"], arrays[f"seed/{i}/context"], list(s["sources"])
            )
        except (KeyError, ValueError) as exc:
            raise CheckpointError(f"{path}: damaged seed record {i}: {exc}") from exc

    train_state = None
    tmeta = meta.get("train_state")
    if tmeta is not None:
        velocity = {
            k[len("train/velocity/") :]: v
            for k, v in arrays.items()
            if k.startswith("train/velocity/")
        }
        order = arrays.get("train/order") if tmeta.get("has_order") else None
        train_state = TrainState(
            epoch=int(tmeta["epoch"]),
            batch=int(tmeta["batch"]),
            rng_state=tmeta["rng_state"],
            velocity=velocity,
            order=order,
            extra=dict(tmeta.get("extra", {})),
            finished=bool(tmeta.get("finished", False)),
        )
    try:
        context = ContextCoding.from_dict(meta["context"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: damaged context record: {exc}") from exc
    n_context = model.config.n_context
    if n_context != context.n_inputs:
        raise CheckpointError(
            f"{path}: the model takes {n_context} context units but its coding gives "
            f"{context.n_inputs} ({', '.join(context.names)}"
            f"{' and a constant unit' if context.constant else ''})"
        )
    return Checkpoint(
        model=model,
        representation=representation,
        seeds=seeds,
        context=context,
        config=dict(meta.get("config") or {}),
        meta=CheckpointMeta.from_dict(meta.get("meta") or {}, str(path)),
        train_state=train_state,
    )
