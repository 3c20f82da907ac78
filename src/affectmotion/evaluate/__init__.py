"""Automatic evaluation of affect control and motion quality.

- :mod:`~affectmotion.evaluate.roles`: semantic body roles for any skeleton;
- :mod:`~affectmotion.evaluate.body`: a motion as a body in metres at 30 fps, its derivatives;
- :mod:`~affectmotion.evaluate.features`: per-window kinematic, postural and Laban descriptors;
- :mod:`~affectmotion.evaluate.table`: the features table of a set of clips (:func:`featurise`);
- :mod:`~affectmotion.evaluate.recogniser`: the affect recogniser trained on recordings only;
- :mod:`~affectmotion.evaluate.metrics`: recognition, rank statistics, Fréchet/kernel distances,
  diversity, foot skating, Hellinger histograms, NPSS, step responses;
- :mod:`~affectmotion.evaluate.scoring`: scoring sets of clips against the recordings;
- :mod:`~affectmotion.evaluate.generation`: the generated sets (zones, transitions, baselines);
- :mod:`~affectmotion.evaluate.assembly` and :mod:`~affectmotion.evaluate.report`: the report's
  contents, ``report.json`` and the self-contained HTML report;
- :mod:`~affectmotion.evaluate.protocols`: whole runs (:func:`evaluate_model`,
  :func:`evaluate_files`), what ``affectmotion evaluate`` calls.
"""

from affectmotion.evaluate.body import Body, to_body
from affectmotion.evaluate.features import (
    FEATURE_NAMES,
    FEATURES,
    motion_features,
    window_features,
)
from affectmotion.evaluate.protocols import (
    EvaluationSettings,
    GenerationSettings,
    evaluate_files,
    evaluate_model,
)
from affectmotion.evaluate.recogniser import (
    AffectRecogniser,
    cross_validate,
    held_out,
    train_recogniser,
)
from affectmotion.evaluate.report import write_report
from affectmotion.evaluate.roles import ROLES, RoleMap, RoleNotFoundError, find_roles, roles_for
from affectmotion.evaluate.scoring import (
    Reference,
    build_reference,
    held_out_summary,
    score_clips,
    score_recorded,
)
from affectmotion.evaluate.table import ClipFeatures, featurise

__all__ = [
    "FEATURES",
    "FEATURE_NAMES",
    "ROLES",
    "AffectRecogniser",
    "Body",
    "ClipFeatures",
    "EvaluationSettings",
    "GenerationSettings",
    "Reference",
    "RoleMap",
    "RoleNotFoundError",
    "build_reference",
    "cross_validate",
    "evaluate_files",
    "evaluate_model",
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
