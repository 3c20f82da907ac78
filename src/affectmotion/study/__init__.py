"""The perceptual study kit: prepare clips as neutral videos, serve a web questionnaire with a
2-D affect grid, store ratings in SQLite, export and analyse them as in the paper.
"""

from affectmotion.study.manifest import SOURCE_KINDS, StudyClip, StudyManifest, load_manifest
from affectmotion.study.stats import analyze, cronbach_alpha, mann_whitney, mean_ci

__all__ = [
    "SOURCE_KINDS",
    "StudyClip",
    "StudyManifest",
    "analyze",
    "cronbach_alpha",
    "load_manifest",
    "mann_whitney",
    "mean_ci",
]
