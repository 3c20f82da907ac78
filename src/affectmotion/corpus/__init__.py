"""Affect-labelled clips: the clip type, built-in corpora and user manifests (zones: affect.py)."""

from affectmotion.corpus.annotation import read_annotation
from affectmotion.corpus.builtin import CORPORA, load_corpus
from affectmotion.corpus.clip import Clip, phase_shifted, time_scaled
from affectmotion.corpus.manifest import load_manifest

__all__ = [
    "CORPORA",
    "Clip",
    "load_corpus",
    "load_manifest",
    "phase_shifted",
    "read_annotation",
    "time_scaled",
]
