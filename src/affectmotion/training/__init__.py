"""Training: typed run configs, the clips and training sets, the CD trainer, seed windows and
their vetting, and the entry points every trainer calls (:func:`train`, :func:`resume`, ...).

    from affectmotion.training import load_config, train
    checkpoint = train("bandai-walk", load_config("small"), seed=3, out="model.npz")
"""

from affectmotion.training.config import (
    DataConfig,
    ModelConfig,
    RunConfig,
    TrainConfig,
    load_config,
)
from affectmotion.training.dataset import PreparedData, TrainingSet, prepare_data
from affectmotion.training.mlp import MLPTrainConfig, train_mlp, train_mlp_baseline
from affectmotion.training.pipeline import (
    resume,
    train,
    train_crbm_baseline,
    train_without_zone,
    vet_again,
)
from affectmotion.training.seeds import Vetting, seed_candidates, seed_windows, vet_seeds
from affectmotion.training.trainer import Trainer, TrainingDivergedError, TrainResult

__all__ = [
    "DataConfig",
    "MLPTrainConfig",
    "ModelConfig",
    "PreparedData",
    "RunConfig",
    "TrainConfig",
    "TrainResult",
    "Trainer",
    "TrainingDivergedError",
    "TrainingSet",
    "Vetting",
    "load_config",
    "prepare_data",
    "resume",
    "seed_candidates",
    "seed_windows",
    "train",
    "train_crbm_baseline",
    "train_mlp",
    "train_mlp_baseline",
    "train_without_zone",
    "vet_again",
    "vet_seeds",
]
