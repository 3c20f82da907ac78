"""Stick-figure renders of motion clips: follow-camera GIF/MP4 videos, frame strips, grids.

Everything here takes positions arrays (:class:`RenderClip`), so it is independent of file
formats; :func:`render_file`, :func:`render_files` and :func:`load_render_clip` read BVH and
position CSV files. Frames are drawn with Pillow after a per-frame perspective projection (no
matplotlib), so a 300-frame MP4 takes seconds.
"""

from affectmotion.apps.render.api import (
    Rendered,
    load_render_clip,
    render_clips,
    render_file,
    render_files,
)
from affectmotion.apps.render.clip import RenderClip, guess_units_per_metre, guess_up_axis
from affectmotion.apps.render.draw import FrameRenderer, Style
from affectmotion.apps.render.labels import LabelsLike, read_frame_labels
from affectmotion.apps.render.scene import CameraPath, follow_camera
from affectmotion.apps.render.strip import StripLayout, render_strip, strip_image, strip_layout

__all__ = [
    "CameraPath",
    "FrameRenderer",
    "LabelsLike",
    "RenderClip",
    "Rendered",
    "StripLayout",
    "Style",
    "follow_camera",
    "guess_units_per_metre",
    "guess_up_axis",
    "load_render_clip",
    "read_frame_labels",
    "render_clips",
    "render_file",
    "render_files",
    "render_strip",
    "strip_image",
    "strip_layout",
]
