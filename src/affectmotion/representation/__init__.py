"""The invertible motion representation: exp maps, body-centric root, standardisation."""

from affectmotion.representation.pipeline import Representation
from affectmotion.representation.root import RootStart

__all__ = ["Representation", "RootStart"]
