"""The name checkpoints give the representation: ``affectmotion.representation.pipeline:
Representation`` (every shipped model). Importing it registers both kinds, so
``Representation().fit(motions)`` and ``Representation.from_state(arrays, meta)`` give the kind
the motions or the state call for (:mod:`~affectmotion.representation.base`)."""

from affectmotion.representation.base import Representation
from affectmotion.representation.points import PointRepresentation
from affectmotion.representation.rotations import RotationRepresentation

__all__ = ["PointRepresentation", "Representation", "RotationRepresentation"]
