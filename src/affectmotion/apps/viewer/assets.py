"""The viewer's files: the vendored three.js, the page script and the motions, as scripts.

Pages load everything as classic scripts, so the same page works from a server and from
``file://`` (where Chromium refuses ES-module imports): ``vendor.js`` holds the source text of
the unmodified three.js modules (``static/vendor/three``, npm ``three`` :data:`THREE_VERSION`),
which ``viewer.js`` loads as ``blob:`` modules whose imports point at each other; ``motions.js``
holds the motions, read with :func:`affectmotion.mocap.files.read_motion` and turned into world
joint positions by the project's forward kinematics
(:func:`affectmotion.apps.web.figure.upload_payload`: names, drawing parents, fps, positions as
base64 little-endian float32), or glTF files as they are (three.js's GLTFLoader poses them).
"""

from __future__ import annotations

import base64
import functools
import html
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from affectmotion.apps.viewer.gltf_input import GLTF_SUFFIXES, gltf_entry
from affectmotion.apps.web.figure import upload_payload
from affectmotion.atomic import atomic_write_text, ensure_dir
from affectmotion.errors import MocapFormatError
from affectmotion.mocap.files import MOTION_SUFFIXES, read_motion

STATIC_DIR = Path(__file__).parent / "static"
VENDOR_DIR = STATIC_DIR / "vendor" / "three"
#: the npm ``three`` release vendored (unmodified, with its LICENSE)
THREE_VERSION = "0.187.0"
#: the three.js modules the page uses, in load order
VENDOR_FILES = (
    "three.core.js",
    "three.module.js",
    "OrbitControls.js",
    "BufferGeometryUtils.js",
    "SkeletonUtils.js",
    "GLTFLoader.js",
)
#: the page's own files, copied next to a static page
PAGE_FILES = ("viewer.js", "viewer.css")
#: a carrier point this close to the ground (a fraction of the figure's height) is hidden
GROUND_CARRIER = 0.15
#: the global names the scripts set and viewer.js reads
VENDOR_GLOBAL = "__affectmotionVendor"
MOTIONS_GLOBAL = "__affectmotionMotions"


@functools.cache
def vendor_script() -> str:
    """The classic script that sets ``window.__affectmotionVendor`` to ``{file: source}`` for
    :data:`VENDOR_FILES` (their text, unmodified)."""
    sources = {name: (VENDOR_DIR / name).read_text(encoding="utf-8") for name in VENDOR_FILES}
    return f"window.{VENDOR_GLOBAL} = {json.dumps(sources)};\n"


def motion_entry(
    path: str | Path,
    name: str | None = None,
    skeleton: str | Path | None = None,
    fps: float | None = None,
) -> dict[str, Any]:
    """One motion file as the viewer's data, labelled ``name`` (default: the file name): what
    :func:`read_motion` reads as joint positions, a glTF file as itself
    (:func:`~affectmotion.apps.viewer.gltf_input.gltf_entry`, posed by three.js in the page).

    Raises:
        MocapFormatError: naming the file, for a file it cannot read or play, or positions
            that are not finite.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in GLTF_SUFFIXES:
        return gltf_entry(path, name)
    if suffix not in MOTION_SUFFIXES:
        raise MocapFormatError(
            path,
            f"not a motion file ({suffix or 'no suffix'}): the viewer plays .bvh, a position "
            ".csv, .glb or .gltf",
        )
    motion = read_motion(path, skeleton=skeleton, fps=fps)
    entry = hide_ground_carrier(upload_payload(motion, str(path)))
    entry["name"] = name or path.name
    return entry


def hide_ground_carrier(entry: dict[str, Any]) -> dict[str, Any]:
    """Hide the carrier point of ``entry`` (the point that carries the global motion, ``root``)
    when it is not a body part but the body's projection on the ground: a top-level point with
    one child whose median height is within :data:`GROUND_CARRIER` of the figure's height of
    the ground (a standard-layout file's ``joint_Root`` under ``Hips``). The bone from it would
    be a pole from the floor to the hips. Returns ``entry``, changed in place."""
    parents, r = entry["parents"], int(entry["root"])
    children = [j for j, p in enumerate(parents) if p == r]
    if parents[r] >= 0 or len(children) != 1 or r in entry["hidden"]:
        return entry
    pos = np.frombuffer(base64.b64decode(entry["positions"]), dtype="<f4")
    heights = pos.reshape(int(entry["frames"]), len(parents), 3)[:, r, 1]
    if np.median(heights) - entry["ground"] > GROUND_CARRIER * entry["height"]:
        return entry
    entry["hidden"] = sorted([*entry["hidden"], r])
    entry["parents"] = [-1 if p == r else p for p in parents]
    return entry


def motions_script(entries: Sequence[dict[str, Any]]) -> str:
    """The classic script that sets ``window.__affectmotionMotions`` to ``entries``."""
    return f"window.{MOTIONS_GLOBAL} = {json.dumps(list(entries), separators=(',', ':'))};\n"


def write_viewer(folder: str | Path, entries: Sequence[dict[str, Any]]) -> list[Path]:
    """Write a static copy of the viewer into ``folder`` (``vendor.js``, ``motions.js``,
    ``viewer.js``, ``viewer.css``); a page shows it with :func:`page_markup`. Returns the
    files written."""
    folder = ensure_dir(Path(folder))
    texts = {"vendor.js": vendor_script(), "motions.js": motions_script(entries)}
    for name in PAGE_FILES:
        texts[name] = (STATIC_DIR / name).read_text(encoding="utf-8")
    written = []
    for name, text in texts.items():
        path = folder / name
        atomic_write_text(path, text)
        written.append(path)
    return written


def page_markup(base: str) -> str:
    """The HTML that shows the viewer whose files (:func:`write_viewer`) are at URL ``base``
    (relative to the page, e.g. ``"viewer/"``): the container and the scripts, in order."""
    b = html.escape(base, quote=True)
    return (
        f"<link rel='stylesheet' href='{b}viewer.css'>"
        "<div id='viewer' class='am-viewer'></div>"
        f"<script src='{b}vendor.js'></script><script src='{b}motions.js'></script>"
        f"<script src='{b}viewer.js'></script>"
    )
