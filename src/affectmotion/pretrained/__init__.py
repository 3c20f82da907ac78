"""Pretrained checkpoints shipped inside the package, and where to find them."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from affectmotion.errors import AffectMotionError, CheckpointError

MODELS = {
    "bandai-walk": "fcrbm-bandai-walk.npz",
    "bandai-walk-2000": "fcrbm-bandai-walk-2000.npz",
    "bandai-walk-tempo": "fcrbm-bandai-walk-tempo.npz",
    "bandai-locomotion": "fcrbm-bandai-locomotion.npz",
    "moda-positions": "fcrbm-moda-positions.npz",
}
DEFAULT = "bandai-walk"
# a bandai-walk model trained to 2000 epochs, as the paper trained for transitions (V.B); its
# recipe is the default's with the paper's past noise 1 (model card)
LONG_TRAINED = "bandai-walk-2000"


def model_names(mark_default: bool = False) -> str:
    """The shipped models' names as a list for messages and ``--help``, from :data:`MODELS`
    (``bandai-walk (default), ...`` with ``mark_default``)."""
    return ", ".join(f"{n} (default)" if mark_default and n == DEFAULT else n for n in MODELS)


def model_path(name: str = DEFAULT) -> Path:
    """Path of a shipped checkpoint by corpus name; a clear error if it is not installed."""
    if name not in MODELS:
        raise CheckpointError(f"no pretrained model named {name!r}: choose one of {model_names()}")
    path = Path(str(resources.files("affectmotion.pretrained") / MODELS[name]))
    if not path.is_file():
        raise AffectMotionError(
            f"the pretrained model {MODELS[name]} is not installed with this package "
            f"(looked for {path}); pass --model CHECKPOINT"
        )
    return path


def default_model_path() -> Path:
    """The checkpoint that ``generate``, ``serve`` and ``evaluate`` use without ``--model``."""
    return model_path(DEFAULT)


def resolve_model(arg: str | Path | None) -> Path:
    """A ``--model`` argument as a checkpoint path: None for the default, the name of a shipped
    model (:data:`MODELS`: ``bandai-walk``, ``bandai-walk-2000``, ``bandai-walk-tempo``,
    ``bandai-locomotion``, ``moda-positions``) when no file of that name exists, else a path.
    A bare name (no folder, no suffix) that is neither a file nor a shipped model is a
    :class:`CheckpointError` that lists the shipped models."""
    if arg is None or str(arg) == "":
        return default_model_path()
    path = Path(arg)
    if str(arg) in MODELS and not path.exists():
        return model_path(str(arg))
    if not path.exists() and not path.suffix and len(path.parts) == 1:
        raise CheckpointError(
            f"model {str(arg)!r}: no such checkpoint file or shipped model; the shipped models "
            f"are {model_names()}"
        )
    return path
