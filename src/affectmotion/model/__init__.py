"""The FCRBM, its baselines, checkpoints and compute backends (training lives in training/).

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
from affectmotion.model.fcrbm import FCRBM, CDResult, Conditioning, FCRBMConfig

__all__ = [
    "CRBM",
    "FCRBM",
    "FORMAT_VERSION",
    "Backend",
    "CDResult",
    "CRBMConfig",
    "Checkpoint",
    "Conditioning",
    "FCRBMConfig",
    "LinearAR",
    "RepeatLast",
    "SeedSet",
    "TrainState",
    "get_backend",
    "load_checkpoint",
    "save_checkpoint",
    "torch_available",
]
