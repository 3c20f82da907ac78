"""Several clips side by side: a grid of follow-camera videos, or a grid of frame strips.

Each clip gets its own panel and camera; videos run to the longest clip (shorter clips hold their
last frame) at one common frame rate, each clip resampled in time so all play in real time.
"""

from __future__ import annotations

import math
import re

import numpy as np
from PIL import Image

from affectmotion.apps.render.clip import RenderClip
from affectmotion.apps.render.draw import FrameRenderer, Style
from affectmotion.apps.render.labels import LabelsLike
from affectmotion.apps.render.strip import strip_image
from affectmotion.errors import ConfigError

_GRID = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")


def _pair(value: str | tuple[int, int], malformed: str) -> tuple[int, int]:
    """Two integers from ``"AxB"`` or a pair; ``malformed`` says what a bad string should be."""
    if not isinstance(value, str):
        a, b = (int(x) for x in value)
        return a, b
    m = _GRID.match(value)
    if not m:
        raise ConfigError(f"{malformed}, got {value!r}")
    return int(m.group(1)), int(m.group(2))


def parse_grid(
    grid: str | tuple[int, int] | None, n: int, *, stacked: bool = False
) -> tuple[int, int]:
    """``(rows, cols)`` from ``"RxC"`` or a tuple; by default near-square (or one column if
    ``stacked``). Raises :class:`ConfigError` when the grid is malformed or too small for ``n``."""
    if grid is None:
        if stacked:
            return n, 1
        cols = math.ceil(math.sqrt(n))
        return math.ceil(n / cols), cols
    rows, cols = _pair(grid, "--grid must look like RxC (e.g. 3x3)")
    if rows < 1 or cols < 1:
        raise ConfigError(f"grid {rows}x{cols} needs at least one row and column")
    if rows * cols < n:
        raise ConfigError(f"grid {rows}x{cols} has {rows * cols} panels for {n} clips")
    return rows, cols


def parse_size(size: str | tuple[int, int]) -> tuple[int, int]:
    """``(W, H)`` from ``"WxH"`` or a tuple; both at least 32 pixels (rounded up to even)."""
    w, h = _pair(size, "--size must look like WxH (e.g. 640x480)")
    if w < 32 or h < 32 or w > 8192 or h > 8192:
        raise ConfigError(f"size {w}x{h} out of range (32..8192 pixels a side)")
    return w + w % 2, h + h % 2


def default_cell_size(n: int) -> tuple[int, int]:
    """Panel size for ``n`` clips: 640x480 alone, smaller in larger grids."""
    if n <= 1:
        return 640, 480
    if n <= 4:
        return 480, 360
    return 360, 270


class GridRenderer:
    """Composites per-clip :class:`FrameRenderer` panels into one frame per output frame.

    ``indices[c]`` maps output frame numbers to clip ``c``'s frames (see
    :func:`~affectmotion.apps.render.video.frame_indices`).
    """

    def __init__(
        self,
        renderers: list[FrameRenderer],
        indices: list[np.ndarray],
        grid: tuple[int, int],
        cell: tuple[int, int],
        *,
        background: tuple[int, int, int] = (255, 255, 255),
        gap: int = 2,
    ) -> None:
        self.renderers = renderers
        self.indices = indices
        self.rows, self.cols = grid
        self.cell = cell
        self.gap = gap
        w = self.cols * cell[0] + (self.cols - 1) * gap
        h = self.rows * cell[1] + (self.rows - 1) * gap
        self.size = (w + w % 2, h + h % 2)
        self._blank = Image.new("RGB", self.size, background)
        self.n_frames = max(len(ix) for ix in indices)

    def origin(self, k: int) -> tuple[int, int]:
        """Top-left pixel of panel ``k`` (row-major)."""
        r, c = divmod(k, self.cols)
        return c * (self.cell[0] + self.gap), r * (self.cell[1] + self.gap)

    def frame(self, t: int) -> Image.Image:
        if len(self.renderers) == 1:
            ix = self.indices[0]
            return self.renderers[0].frame(int(ix[min(t, len(ix) - 1)]))
        img = self._blank.copy()
        for k, (ren, ix) in enumerate(zip(self.renderers, self.indices, strict=True)):
            img.paste(ren.frame(int(ix[min(t, len(ix) - 1)])), self.origin(k))
        return img


def strip_grid(
    clips: list[RenderClip],
    grid: tuple[int, int],
    *,
    every: int = 16,
    height: int = 260,
    labels: list[LabelsLike] | None = None,
    label: str | None = None,
    style: Style | None = None,
    gap: int = 6,
) -> Image.Image:
    """Frame strips of several clips in a grid; every panel as large as the largest strip."""
    images = []
    for k, clip in enumerate(clips):
        lab = None if labels is None else labels[k]
        img, _ = strip_image(clip, every=every, labels=lab, height=height, style=style)
        images.append(img)
    rows, cols = grid
    cw = max(im.size[0] for im in images)
    ch = max(im.size[1] for im in images)
    w = cols * cw + (cols - 1) * gap
    h = rows * ch + (rows - 1) * gap
    canvas = Image.new("RGB", (w + w % 2, h + h % 2), (255, 255, 255))
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        canvas.paste(im, (c * (cw + gap), r * (ch + gap)))
    # Thin separators between panels.
    arr = np.asarray(canvas).copy()
    for c in range(1, cols):
        x = c * (cw + gap) - gap // 2 - 1
        arr[:, x : x + 1] = 215
    for r in range(1, rows):
        y = r * (ch + gap) - gap // 2 - 1
        arr[y : y + 1, :] = 215
    canvas = Image.fromarray(arr)
    if label:
        from PIL import ImageDraw

        from affectmotion.apps.render.draw import font, text_size

        fnt = font(max(12, height // 16))
        measure = ImageDraw.Draw(canvas)
        tw, th = text_size(measure, label, fnt)
        out = Image.new("RGB", (canvas.size[0], canvas.size[1] + th * 2), (255, 255, 255))
        out.paste(canvas, (0, 0))
        ImageDraw.Draw(out).text(
            ((out.size[0] - tw) / 2, canvas.size[1] + th / 2), label, fill=(30, 30, 36), font=fnt
        )
        canvas = out
        if canvas.size[1] % 2:
            canvas = canvas.crop((0, 0, canvas.size[0], canvas.size[1] + 1))
    return canvas
