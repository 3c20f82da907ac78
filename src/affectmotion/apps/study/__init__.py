"""The perceptual study kit: prepare clips as neutral videos, serve a web questionnaire with a
2-D affect grid, store ratings in SQLite, export and analyse them as in the paper.
"""

from typing import Any

from affectmotion.apps.study.manifest import SOURCE_KINDS, StudyClip, StudyManifest, load_manifest

_STATS = ("analyze", "cronbach_alpha", "mann_whitney", "mean_ci")

__all__ = ["SOURCE_KINDS", "StudyClip", "StudyManifest", "load_manifest", *_STATS]


def __getattr__(name: str) -> Any:
    # the statistics import scipy.stats (about a second): load them only when asked for
    if name in _STATS:
        from affectmotion.apps.study import stats

        return getattr(stats, name)
    raise AttributeError(f"module 'affectmotion.apps.study' has no attribute {name!r}")
