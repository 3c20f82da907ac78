"""Automatic evaluation of affect control and motion quality.

- :mod:`~affectmotion.evaluate.roles`: semantic body roles for any skeleton;
- :mod:`~affectmotion.evaluate.features`: per-window kinematic, postural and Laban descriptors in
  metres at 30 fps;
- :mod:`~affectmotion.evaluate.recogniser`: the affect recogniser trained on recordings only;
- :mod:`~affectmotion.evaluate.metrics`: recognition, rank statistics, Fréchet/kernel distances,
  diversity, foot skating, Hellinger histograms, NPSS, step responses;
- :mod:`~affectmotion.evaluate.protocol` and :mod:`~affectmotion.evaluate.generation`: scoring
  sets of clips (generated, baselines, any files) against the recordings;
- :mod:`~affectmotion.evaluate.report`: ``report.json`` and the self-contained HTML report.
"""

from affectmotion.evaluate.features import (
    FEATURE_NAMES,
    FEATURES,
    Body,
    motion_features,
    to_body,
    window_features,
)
from affectmotion.evaluate.protocol import (
    ClipFeatures,
    Reference,
    build_reference,
    featurise,
    held_out,
    held_out_summary,
    score_clips,
    score_recorded,
    train_recogniser,
)
from affectmotion.evaluate.recogniser import AffectRecogniser, cross_validate
from affectmotion.evaluate.report import write_report
from affectmotion.evaluate.roles import ROLES, RoleMap, RoleNotFoundError, find_roles, roles_for

__all__ = [
    "FEATURES",
    "FEATURE_NAMES",
    "ROLES",
    "AffectRecogniser",
    "Body",
    "ClipFeatures",
    "Reference",
    "RoleMap",
    "RoleNotFoundError",
    "build_reference",
    "cross_validate",
    "featurise",
    "find_roles",
    "held_out",
    "held_out_summary",
    "motion_features",
    "roles_for",
    "score_clips",
    "score_recorded",
    "to_body",
    "train_recogniser",
    "window_features",
    "write_report",
]
