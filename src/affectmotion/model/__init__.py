"""The FCRBM, its trainer, checkpoints, compute backends and baselines.

Importing this package never imports PyTorch; the torch backend loads it on demand.
"""

from affectmotion.model.backend import Backend, get_backend, torch_available
from affectmotion.model.baselines import CRBM, CRBMConfig, LinearAR, RepeatLast
from affectmotion.model.checkpoint import (
    FORMAT_VERSION,
    Checkpoint,
    SeedSet,
    TrainState,
    load_checkpoint,
    save_checkpoint,
)
from affectmotion.model.context import ContextCoding
from affectmotion.model.fcrbm import FCRBM, CDResult, Conditioning, FCRBMConfig
from affectmotion.model.train import (
    RunConfig,
    TrainConfig,
    Trainer,
    TrainingDivergedError,
    TrainingSet,
    load_config,
)

__all__ = [
    "CRBM",
    "FCRBM",
    "FORMAT_VERSION",
    "Backend",
    "CDResult",
    "CRBMConfig",
    "Checkpoint",
    "Conditioning",
    "ContextCoding",
    "FCRBMConfig",
    "LinearAR",
    "RepeatLast",
    "RunConfig",
    "SeedSet",
    "TrainConfig",
    "TrainState",
    "Trainer",
    "TrainingDivergedError",
    "TrainingSet",
    "get_backend",
    "load_checkpoint",
    "load_config",
    "save_checkpoint",
    "torch_available",
]
