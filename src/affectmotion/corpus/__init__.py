"""Affect-labelled clips: the clip type, zones, built-in corpora and user manifests."""

from affectmotion.corpus.annotation import read_annotation
from affectmotion.corpus.builtin import CORPORA, load_corpus
from affectmotion.corpus.clip import (
    ZONES,
    Clip,
    level_of,
    phase_shifted,
    time_scaled,
    zone_centre,
    zone_of,
)
from affectmotion.corpus.manifest import load_manifest

__all__ = [
    "CORPORA",
    "ZONES",
    "Clip",
    "level_of",
    "load_corpus",
    "load_manifest",
    "phase_shifted",
    "read_annotation",
    "time_scaled",
    "zone_centre",
    "zone_of",
]
