"""The rendering entry points other modules call: files or clips in, GIF/MP4/PNG out.

- :func:`render_file`: a BVH or position CSV to a GIF/MP4 (follow camera) or PNG (frame strip);
- :func:`render_clips`: several :class:`RenderClip` side by side in one GIF/MP4/PNG;
- :func:`render_strip` (from :mod:`affectmotion.apps.render.strip`): one clip's frame strip;
- :func:`load_render_clip`: read a motion file into a :class:`RenderClip`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from affectmotion.apps.render.clip import RenderClip
from affectmotion.apps.render.draw import FrameRenderer, Style
from affectmotion.apps.render.grid import (
    GridRenderer,
    default_cell_size,
    parse_grid,
    parse_size,
    strip_grid,
)
from affectmotion.apps.render.strip import LabelsLike, render_strip, slice_labels
from affectmotion.apps.render.video import (
    default_fps,
    frame_indices,
    output_kind,
    write_png,
    write_video,
)
from affectmotion.errors import ConfigError, MocapFormatError

INPUT_SUFFIXES = (".bvh", ".csv")


def load_render_clip(path: str | Path, title: str | None = None) -> RenderClip:
    """Read a ``.bvh`` (or a MoDa-style position ``.csv``) as a :class:`RenderClip`.

    Units and up axis are guessed (see :meth:`RenderClip.from_motion`); the title defaults to the
    file's stem.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in INPUT_SUFFIXES:
        raise MocapFormatError(
            path, f"cannot render a {suffix or 'suffix-less'} file; expected .bvh or .csv"
        )
    if not path.is_file():
        raise MocapFormatError(path, "no such file")
    if suffix == ".bvh":
        from affectmotion.mocap.bvh import read_bvh

        motion = read_bvh(path)
    else:
        from affectmotion.mocap.positions import read_position_csv

        motion = read_position_csv(path)
    try:
        return RenderClip.from_motion(motion, title=path.stem if title is None else title)
    except ConfigError as exc:
        raise MocapFormatError(path, str(exc)) from None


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
    rows, cols = parse_grid(grid, len(clips), stacked=kind == "png")
    if kind == "png":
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
    out_fps = min(default_fps(c.fps) for c in clips) if fps is None else float(fps)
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


def _with_caption(frame, label: str, size: tuple[int, int]):
    from PIL import ImageDraw

    from affectmotion.apps.render.draw import font, text_size

    fnt = font(max(12, size[1] // 30))

    def draw(t: int):
        img = frame(t)
        d = ImageDraw.Draw(img)
        tw, th = text_size(d, label, fnt)
        x, y = (size[0] - tw) / 2, size[1] - th - size[1] // 50 - 4
        d.rectangle([x - 6, y - 3, x + tw + 6, y + th + 8], fill=(255, 255, 255))
        d.text((x, y), label, fill=(30, 30, 36), font=fnt)
        return img

    return draw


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
    under a strip's poses.
    """
    output_kind(out)  # reject a bad suffix before reading anything
    clip = load_render_clip(path, title)
    if start or frames is not None:
        clip = clip.slice(start, frames)
        labels = slice_labels(labels, start, start + clip.n_frames)
    if output_kind(out) == "png":
        height = 300 if size is None else parse_size(size)[1]
        return render_strip(clip, out, every=every, labels=labels, label=label, height=height)
    return render_clips([clip], out, fps=fps, size=size, label=label, view=view, progress=progress)
