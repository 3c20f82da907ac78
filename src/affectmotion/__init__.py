"""affectmotion: affect-expressive motion generation with Factored Conditional RBMs."""

from affectmotion.errors import AffectMotionError

__version__ = "0.1.0"
__all__ = ["AffectMotionError", "__version__"]
