"""Training: typed run configs, the training set, the CD trainer, seed windows and their vetting."""

from affectmotion.training.trainer import (
    RunConfig,
    TrainConfig,
    Trainer,
    TrainingDivergedError,
    TrainingSet,
    load_config,
)

__all__ = [
    "RunConfig",
    "TrainConfig",
    "Trainer",
    "TrainingDivergedError",
    "TrainingSet",
    "load_config",
]
