"""The invertible motion representation: exp maps, body-centric root, standardisation; one
class per kind (joint rotations, points), a named column layout and a stepwise inverse."""

from affectmotion.representation.layout import ColumnLayout
from affectmotion.representation.pipeline import (
    PointRepresentation,
    Representation,
    RotationRepresentation,
)
from affectmotion.representation.root import RootStart
from affectmotion.representation.stepwise import FramePoses, RootTrack, StepwiseInverse

__all__ = [
    "ColumnLayout",
    "FramePoses",
    "PointRepresentation",
    "Representation",
    "RootStart",
    "RootTrack",
    "RotationRepresentation",
    "StepwiseInverse",
]
