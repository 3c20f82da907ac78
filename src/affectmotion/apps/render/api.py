"""The rendering entry points other modules call: files or clips in, GIF/MP4/PNG out.

- :func:`render_file`: a BVH or position CSV to a GIF/MP4 (follow camera) or PNG (frame strip);
- :func:`render_files`: several of them side by side (what ``affectmotion render`` calls);
- :func:`render_clips`: several :class:`RenderClip` side by side in one GIF/MP4/PNG;
- :func:`render_strip` (from :mod:`affectmotion.apps.render.strip`): one clip's frame strip;
- :func:`load_render_clip`: read a motion file into a :class:`RenderClip`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from PIL import Image

from affectmotion.apps.render.clip import RenderClip
from affectmotion.apps.render.draw import FrameRenderer, Style
from affectmotion.apps.render.grid import (
    GridRenderer,
    default_cell_size,
    parse_grid,
    parse_size,
    strip_grid,
)
from affectmotion.apps.render.labels import LabelsLike, read_frame_labels, slice_labels
from affectmotion.apps.render.strip import render_strip
from affectmotion.apps.render.video import (
    MAX_SIDE,
    check_fps,
    default_fps,
    frame_indices,
    output_kind,
    write_png,
    write_video,
)
from affectmotion.errors import ConfigError, MocapFormatError


def load_render_clip(
    path: str | Path,
    title: str | None = None,
    skeleton: str | Path | None = None,
    csv_fps: float | None = None,
) -> RenderClip:
    """Read a ``.bvh`` (or a MoDa-style position ``.csv``) as a :class:`RenderClip`.

    Units and up axis are guessed (see :meth:`RenderClip.from_motion`); the title defaults to the
    file's stem. A position CSV's ``skeleton`` (``.skel``) and ``csv_fps`` default to its
    sidecar's, else the ``.skel`` beside it and 120 fps
    (:func:`~affectmotion.mocap.files.read_motion`); ``csv_fps`` is only used for a CSV whose
    sidecar states no rate.
    """
    from affectmotion.mocap.files import read_motion

    path = Path(path)
    motion = read_motion(path, skeleton, csv_fps)
    try:
        return RenderClip.from_motion(motion, title=path.stem if title is None else title)
    except ConfigError as exc:
        raise MocapFormatError(path, str(exc)) from None


#: Most poses one frame strip may draw (its width grows with them).
MAX_STRIP_POSES = 1000


def check_strip(clips: Sequence[RenderClip], every: int) -> None:
    """ConfigError when a clip's frame strip would draw more than :data:`MAX_STRIP_POSES`."""
    if every < 1:
        raise ConfigError(f"--every must be a positive number of frames, got {every}")
    for c in clips:
        poses = math.ceil(c.n_frames / every)
        if poses > MAX_STRIP_POSES:
            raise ConfigError(
                f"clip {c.title!r}: a strip of {c.n_frames} frames with --every {every} draws "
                f"{poses} poses, more than {MAX_STRIP_POSES}: use a larger --every or fewer "
                "--frames"
            )


def render_clips(
    clips: Sequence[RenderClip],
    out: str | Path,
    *,
    grid: str | tuple[int, int] | None = None,
    fps: float | None = None,
    size: str | tuple[int, int] | None = None,
    every: int = 16,
    label: str | None = None,
    labels: Sequence[LabelsLike] | None = None,
    view: str = "three-quarter",
    ground: bool = True,
    style: Style | None = None,
    progress: bool = True,
) -> Path:
    """Render clips side by side into ``out`` and return it; the suffix picks the output.

    ``.gif``/``.mp4``: one follow-camera panel per clip (``size`` is a panel, default 640x480
    for one clip, smaller for more), played at ``fps`` (default: the clips' own rate, 30 for
    120 fps captures). ``.png``: one frame strip per clip (every ``every``-th frame; ``size``'s
    height sets the figure height), stacked in one column unless ``grid`` ("RxC") says otherwise.
    Each panel is titled with its clip's ``title``; ``label`` is written at the bottom.
    """
    out = Path(out)
    kind = output_kind(out)
    clips = list(clips)
    if not clips:
        raise ConfigError(f"{out}: no clips to render")
    if labels is not None and len(labels) != len(clips):
        raise ConfigError(f"{len(labels)} label sets for {len(clips)} clips")
    if fps is not None:
        fps = check_fps(fps)  # refused for a .png too, where it does not apply
    rows, cols = parse_grid(grid, len(clips), stacked=kind == "png")
    if kind == "png":
        check_strip(clips, every)
        height = 260 if size is None else parse_size(size)[1]
        img = strip_grid(
            clips,
            (rows, cols),
            every=every,
            height=height,
            labels=labels,
            label=label,
            style=style,
        )
        return write_png(out, img)

    cell = default_cell_size(len(clips)) if size is None else parse_size(size)
    if cols * cell[0] > MAX_SIDE or rows * cell[1] > MAX_SIDE:
        raise ConfigError(
            f"{out}: a {rows}x{cols} grid of {cell[0]}x{cell[1]} panels makes frames of "
            f"{cols * cell[0]}x{rows * cell[1]} pixels, more than {MAX_SIDE} a side: "
            "use a smaller --size or --grid"
        )
    out_fps = min(default_fps(c.fps) for c in clips) if fps is None else fps
    indices = [frame_indices(c.n_frames, c.fps, out_fps) for c in clips]
    renderers = [
        FrameRenderer(
            c,
            cell,
            style=style,
            view=view,
            ground=ground,
            label=label if len(clips) == 1 else None,
        )
        for c in clips
    ]
    grid_r = GridRenderer(renderers, indices, (rows, cols), cell)
    frame = grid_r.frame
    if label and len(clips) > 1:
        frame = _with_caption(grid_r.frame, label, grid_r.size)
    return write_video(out, frame, grid_r.n_frames, out_fps, progress=progress)


def _with_caption(
    frame: Callable[[int], Image.Image], label: str, size: tuple[int, int]
) -> Callable[[int], Image.Image]:
    from PIL import ImageDraw

    from affectmotion.apps.render.draw import font, text_size

    fnt = font(max(12, size[1] // 30))

    def draw(t: int) -> Image.Image:
        img = frame(t)
        d = ImageDraw.Draw(img)
        tw, th = text_size(d, label, fnt)
        x, y = (size[0] - tw) / 2, size[1] - th - size[1] // 50 - 4
        d.rectangle([x - 6, y - 3, x + tw + 6, y + th + 8], fill=(255, 255, 255))
        d.text((x, y), label, fill=(30, 30, 36), font=fnt)
        return img

    return draw


@dataclass(frozen=True)
class Rendered:
    """What :func:`render_files` wrote: the file, how many clips, the longest clip's frames."""

    path: Path
    n_clips: int
    n_frames: int


def render_files(
    paths: Sequence[str | Path],
    out: str | Path,
    *,
    titles: Sequence[str | None] | None = None,
    labels: Sequence[LabelsLike | str | Path] | None = None,
    start: int = 0,
    frames: int | None = None,
    grid: str | tuple[int, int] | None = None,
    fps: float | None = None,
    size: str | tuple[int, int] | None = None,
    every: int = 16,
    label: str | None = None,
    view: str = "three-quarter",
    ground: bool = True,
    progress: bool = True,
    skeleton: str | Path | None = None,
    csv_fps: float | None = None,
) -> Rendered:
    """Render BVH or position CSV files to ``out``, the suffix picking the output: one file as
    a frame strip (``.png``) or a follow-camera video (``.gif``/``.mp4``), several side by side
    as :func:`render_clips` does.

    ``titles`` has one title per file (None: the file's stem, "": no title); ``labels`` one
    entry per file for frame strips: per-frame values, or a ``.npy``/``.csv`` file of them
    (:func:`~affectmotion.apps.render.labels.read_frame_labels`); ``start``/``frames`` select a
    frame range of every file; ``skeleton`` and ``csv_fps`` are the bone graph and frame rate
    of position CSVs without a sidecar (:func:`load_render_clip`).
    """
    out = Path(out)
    kind = output_kind(out)  # a bad suffix is refused before anything is read
    if titles is not None and len(titles) != len(paths):
        raise ConfigError(f"--titles has {len(titles)} titles for {len(paths)} inputs")
    if labels is not None and len(labels) != len(paths):
        raise ConfigError(f"--labels has {len(labels)} files for {len(paths)} inputs")
    if labels is not None and kind != "png":
        raise ConfigError("--labels is written under frame strips: use a .png output")
    if every < 1:
        raise ConfigError(f"--every must be a positive number of frames, got {every}")
    if fps is not None:
        fps = check_fps(fps)  # refused for a .png too, where it does not apply
    if csv_fps is not None:
        csv_fps = check_fps(csv_fps, "the frame rate of position CSVs (--fps)")
    clips: list[RenderClip] = []
    clip_labels: list[LabelsLike] = []
    for k, path in enumerate(paths):
        clip = load_render_clip(path, None if titles is None else titles[k], skeleton, csv_fps)
        lab = None if labels is None else labels[k]
        if isinstance(lab, str | Path):
            lab = read_frame_labels(lab, clip.n_frames)
        if start or frames is not None:
            clip = clip.slice(start, frames)
            lab = slice_labels(lab, start, start + clip.n_frames)
        clips.append(clip)
        clip_labels.append(lab)
    if kind == "png":
        check_strip(clips, every)
    if len(clips) == 1 and kind == "png" and grid is None:
        height = 300 if size is None else parse_size(size)[1]
        render_strip(clips[0], out, every=every, labels=clip_labels[0], label=label, height=height)
    else:
        render_clips(
            clips,
            out,
            grid=grid,
            fps=fps,
            size=size,
            every=every,
            label=label,
            labels=None if labels is None else clip_labels,
            view=view,
            ground=ground,
            progress=progress,
        )
    return Rendered(out, len(clips), max(c.n_frames for c in clips))


def render_file(
    path: str | Path,
    out: str | Path,
    *,
    title: str | None = None,
    fps: float | None = None,
    size: str | tuple[int, int] | None = None,
    every: int = 16,
    start: int = 0,
    frames: int | None = None,
    label: str | None = None,
    labels: LabelsLike = None,
    view: str = "three-quarter",
    progress: bool = True,
) -> Path:
    """Render a BVH or position CSV to ``out``: GIF/MP4 video or PNG frame strip by suffix.

    ``start``/``frames`` select a frame range of the file; ``labels`` (per frame) are written
    under a strip's poses (a video has none).
    """
    strip_labels = None if labels is None or output_kind(out) != "png" else [labels]
    return render_files(
        [path],
        out,
        titles=[title],
        labels=strip_labels,
        start=start,
        frames=frames,
        fps=fps,
        size=size,
        every=every,
        label=label,
        view=view,
        progress=progress,
    ).path
