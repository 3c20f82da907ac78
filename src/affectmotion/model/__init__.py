"""The FCRBM, its baselines, checkpoints and compute backends (training lives in training/).

Importing this package never imports PyTorch; the torch backend loads it on demand.
"""

from affectmotion.model.backend import Backend, get_backend, torch_available
from affectmotion.model.baselines import LinearAR, RepeatLast
from affectmotion.model.checkpoint import (
    FORMAT_VERSION,
    Checkpoint,
    SeedSet,
    TrainState,
    load_checkpoint,
    save_checkpoint,
)
from affectmotion.model.crbm import CRBM, CRBMConfig
from affectmotion.model.fcrbm import FCRBM, Conditioning, FCRBMConfig
from affectmotion.model.gibbs import GibbsKernel, GibbsModel
from affectmotion.model.mlp import MLP, MLPConfig
from affectmotion.model.protocol import (
    CDResult,
    ConditionalRBM,
    FrameData,
    Predictor,
    SamplingKernel,
)

__all__ = [
    "CRBM",
    "FCRBM",
    "FORMAT_VERSION",
    "MLP",
    "Backend",
    "CDResult",
    "CRBMConfig",
    "Checkpoint",
    "ConditionalRBM",
    "Conditioning",
    "FCRBMConfig",
    "FrameData",
    "GibbsKernel",
    "GibbsModel",
    "LinearAR",
    "MLPConfig",
    "Predictor",
    "RepeatLast",
    "SamplingKernel",
    "SeedSet",
    "TrainState",
    "get_backend",
    "load_checkpoint",
    "save_checkpoint",
    "torch_available",
]
