"""Frame strips like the paper's Fig. 5: every k-th frame as a skeleton, spaced along the path.

The walking path (the smoothed pelvis track) is unrolled onto a straight line, so a curved or
figure-8 walk still reads left to right: each sampled pose is expressed in its own path frame
(travel direction -> strip +X) and placed at its arc length along the path. Poses closer than
``min_gap`` (clips that stay in place) are pushed apart. An orthographic camera looks from the
side, a little from the front and above, so every skeleton is drawn at the same scale; the
sampled frame numbers and per-frame labels (e.g. ``v=+0.8 a=-0.5``) are written underneath.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from affectmotion.apps.render.clip import RenderClip
from affectmotion.apps.render.draw import Style, font, text_size
from affectmotion.apps.render.labels import LabelsLike, label_texts
from affectmotion.apps.render.scene import look_at_basis, rotate_y, smooth_track
from affectmotion.apps.render.video import output_kind, write_png
from affectmotion.errors import ConfigError


@dataclass
class StripLayout:
    """Where everything goes in a strip image (pixel coordinates at the output size)."""

    frames: np.ndarray  # (S,) sampled frame indices of the clip
    points: np.ndarray  # (S, P, 2) every point of every sampled pose
    depth: np.ndarray  # (S, P) distance along the view direction (larger = farther)
    shadow: np.ndarray  # (S, P, 2) the points dropped onto the ground
    head: np.ndarray | None  # (S, 2) head-dot centres
    head_radius: float  # pixels
    pelvis_x: np.ndarray  # (S,) pixel column under each pose, for its caption
    ground_y: float  # pixel row of the ground line at the path
    ground_quad: np.ndarray  # (4, 2) the ground band drawn under the figures
    size: tuple[int, int]  # (W, H) of the image
    scale: float  # pixels per metre
    text_top: float  # first row of the per-sample captions


#: Most pixels a frame strip may have (its width follows the path the figure walks).
MAX_STRIP_PIXELS = 100_000_000


def sample_frames(n_frames: int, every: int, start: int = 0) -> np.ndarray:
    """Frames ``start, start + every, ...`` below ``n_frames``."""
    if every < 1:
        raise ConfigError(f"--every must be a positive number of frames, got {every}")
    if not 0 <= start < n_frames:
        raise ConfigError(f"start frame {start} outside 0..{n_frames - 1}")
    return np.arange(start, n_frames, every, dtype=np.int64)


def _path_headings(track: np.ndarray, fps: float, facing: np.ndarray) -> np.ndarray:
    """Travel heading (radians, 0 = +Z, +pi/2 = +X) per frame, held where the figure stands."""
    n = len(track)
    face = float(np.arctan2(facing[0], facing[2]))
    if n < 2:
        return np.full(n, face)
    vel = np.gradient(track, axis=0) * fps
    speed = np.linalg.norm(vel, axis=1)
    moving = speed > 0.15
    total = float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum())
    if total < 0.5 or moving.sum() < 2:
        return np.full(n, face)
    ang = np.unwrap(np.arctan2(vel[moving, 0], vel[moving, 1]))
    return np.interp(np.arange(n), np.flatnonzero(moving), ang)


def strip_layout(
    clip: RenderClip,
    *,
    every: int = 16,
    start: int = 0,
    height: int = 300,
    azimuth: float = 25.0,
    elevation: float = 8.0,
    min_gap: float | None = None,
    margin: int | None = None,
    title: bool = False,
    style: Style | None = None,
) -> StripLayout:
    """Compute the strip's geometry. ``height`` is the pixel height of the figure band.

    ``min_gap`` (metres, default 0.4 x figure height) is the least spacing between poses;
    ``title`` reserves a title row. The returned size covers the figures only: captions are
    added below ``text_top`` by :func:`strip_image`.
    """
    style = style or Style()
    fig = clip.figure
    world = fig.world
    frames = sample_frames(clip.n_frames, every, start)
    gap = 0.4 * fig.height if min_gap is None else float(min_gap)

    track = smooth_track(world[:, fig.pelvis][:, [0, 2]], clip.fps, 0.5)
    heading = _path_headings(track, clip.fps, fig.facing)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(track, axis=0), axis=1))])

    # Strip positions: arc length along the path, at least ``gap`` apart.
    xs = np.zeros(len(frames))
    for k in range(1, len(frames)):
        xs[k] = xs[k - 1] + max(arc[frames[k]] - arc[frames[k - 1]], gap)

    # Each pose in its own path frame: travel direction -> +X (rotate about Y by pi/2 - heading).
    # ``azimuth`` turns every pose towards the viewer about its own vertical axis, so the strip
    # itself stays level while the bodies are seen a little from the front.
    def place(points: np.ndarray, k: int, f: int) -> np.ndarray:
        rel = points - np.array([track[f, 0], 0.0, track[f, 1]])
        rel = rotate_y(rel, float(np.degrees(np.pi / 2 - heading[f])) - azimuth)
        rel[..., 0] += xs[k]
        return rel

    local = np.stack([place(world[f], k, f) for k, f in enumerate(frames)])  # (S, P, 3)
    head_local = None
    if fig.head_centre is not None:
        head_local = np.stack([place(fig.head_centre[f], k, f) for k, f in enumerate(frames)])

    # Orthographic camera on the strip's +Z side, looking a little down.
    el = np.radians(elevation)
    eye = np.array([0.0, np.sin(el), np.cos(el)])
    basis = look_at_basis(eye[None], np.zeros((1, 3)))[0]

    def to_view(p: np.ndarray) -> np.ndarray:
        return p @ basis.T

    scale = height / (fig.height * 1.25)
    head_r = fig.head_radius * scale
    lw = max(2.0, style.line_width * height * 1.2)
    v = to_view(local)
    flat = local.copy()
    flat[..., 1] = 0.0
    vs = to_view(flat)
    half_width = 0.45  # metres of ground band either side of the path
    ground_pts = np.array(
        [
            [xs[0] - 0.6, 0.0, -half_width],
            [xs[-1] + 0.6, 0.0, -half_width],
            [xs[-1] + 0.6, 0.0, half_width],
            [xs[0] - 0.6, 0.0, half_width],
        ]
    )
    vg = to_view(ground_pts)
    drawn = np.unique(fig.bones)
    extent_src = [v[:, drawn].reshape(-1, 3), vs[:, drawn].reshape(-1, 3), vg]
    if head_local is not None:
        hv = to_view(head_local)
        extent_src.append(hv + np.array([head_r / scale, head_r / scale, 0.0]))
        extent_src.append(hv - np.array([head_r / scale, head_r / scale, 0.0]))
    allv = np.concatenate(extent_src)
    font_px = max(10, round(style.font_size * height * 1.1))
    margin = round(0.08 * height) if margin is None else int(margin)
    top = margin + (round(font_px * 1.6) if title else 0)
    x_min, x_max = allv[:, 0].min(), allv[:, 0].max()
    y_min, y_max = allv[:, 1].min(), allv[:, 1].max()
    fig_h = (y_max - y_min) * scale
    text_top = top + fig_h + margin * 0.5
    width = int(np.ceil((x_max - x_min) * scale + 2 * margin + lw))
    total_h = int(np.ceil(text_top))
    if width * total_h > MAX_STRIP_PIXELS:  # e.g. a root that jumps kilometres in one frame
        raise ConfigError(
            f"clip {clip.title!r}: its frame strip would be {width}x{total_h} pixels, more than "
            f"{MAX_STRIP_PIXELS:,}: the figure travels too far for a strip (check the file's "
            "root positions, or render fewer --frames)"
        )

    def to_px(vv: np.ndarray) -> np.ndarray:
        px = margin + lw / 2 + (vv[..., 0] - x_min) * scale
        py = top + (y_max - vv[..., 1]) * scale
        return np.stack([px, py], axis=-1)

    pelvis_x = to_px(v[:, fig.pelvis])[:, 0]
    return StripLayout(
        frames=frames,
        points=to_px(v),
        depth=-v[..., 2],
        shadow=to_px(vs),
        head=None if head_local is None else to_px(to_view(head_local)),
        head_radius=float(head_r),
        pelvis_x=pelvis_x,
        ground_y=float(to_px(to_view(np.zeros((1, 3))))[0, 1]),
        ground_quad=to_px(vg),
        size=(width + (width % 2), total_h + (total_h % 2)),
        scale=float(scale),
        text_top=float(text_top),
    )


def strip_image(
    clip: RenderClip,
    *,
    every: int = 16,
    start: int = 0,
    labels: LabelsLike = None,
    title: str | None = None,
    label: str | None = None,
    height: int = 300,
    frame_numbers: bool = True,
    style: Style | None = None,
    supersample: int = 2,
    layout: StripLayout | None = None,
) -> tuple[Image.Image, StripLayout]:
    """Draw the strip; returns the RGB image and its :class:`StripLayout`."""
    style = style or Style()
    title = clip.title if title is None else title
    frames = sample_frames(clip.n_frames, every, start)
    texts = label_texts(clip, frames, labels)
    numbers = [f"#{f}" for f in frames] if frame_numbers else [""] * len(frames)
    rows = int(any(numbers)) + int(any(texts))
    font_px = max(10, round(style.font_size * height * 1.1))
    if layout is None:
        layout = strip_layout(
            clip, every=every, start=start, height=height, title=bool(title), style=style
        )
    # Captions (frame number, then the label) go on two staggered rows if they would overlap.
    measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    fnt = font(font_px)
    small = font(max(9, round(font_px * 0.85)))
    line_h = font_px * 1.35
    spacing = float(np.diff(layout.pelvis_x).min()) if len(layout.frames) > 1 else 1e9
    widest = max(
        [text_size(measure, t, fnt)[0] for t in texts if t]
        + [text_size(measure, t, small)[0] for t in numbers if t]
        + [1]
    )
    stagger = rows > 0 and widest > 0.95 * spacing
    n_lines = rows * (2 if stagger else 1) + (1 if label else 0)
    total_h = int(np.ceil(layout.text_top + n_lines * line_h + round(0.05 * height)))
    layout = replace(layout, size=(layout.size[0], total_h + total_h % 2))
    ss = max(1, int(supersample))
    w, h = layout.size
    img = Image.new("RGB", (w * ss, h * ss), style.plain_background)
    draw = ImageDraw.Draw(img)
    fig = clip.figure
    lw = max(2 * ss, round(style.line_width * height * 1.2 * ss))

    draw.polygon([tuple(p) for p in (layout.ground_quad * ss).tolist()], fill=style.tile_light)
    for k in range(len(layout.frames)):
        sp = layout.shadow[k] * ss
        for a, b in fig.bones:
            draw.line([tuple(sp[a]), tuple(sp[b])], fill=style.shadow, width=lw)
    colours = [style.side_colour(int(s)) for s in fig.bone_side]
    r = lw / 2
    hr = layout.head_radius * ss
    for k in range(len(layout.frames)):
        pts = layout.points[k] * ss
        depth = layout.depth[k]
        order = np.argsort(-(depth[fig.bones[:, 0]] + depth[fig.bones[:, 1]]), kind="stable")
        for b in order:
            pa, pb = tuple(pts[fig.bones[b, 0]]), tuple(pts[fig.bones[b, 1]])
            draw.line([pa, pb], fill=colours[b], width=lw)
            for x, y in (pa, pb):
                draw.ellipse([x - r, y - r, x + r, y + r], fill=colours[b])
        if layout.head is not None:
            x, y = layout.head[k] * ss
            draw.ellipse([x - hr, y - hr, x + hr, y + hr], fill=style.centre)
    if ss > 1:
        img = img.reduce(ss)

    draw = ImageDraw.Draw(img)
    y0 = layout.text_top
    for k, x in enumerate(layout.pelvis_x):
        shift = (k % 2) * line_h * max(rows, 1) if stagger else 0.0
        y = y0 + shift
        if numbers[k]:
            tw, _ = text_size(draw, numbers[k], small)
            draw.text((x - tw / 2, y), numbers[k], fill=(110, 110, 118), font=small)
            y += line_h
        if texts[k]:
            tw, _ = text_size(draw, texts[k], fnt)
            draw.text((x - tw / 2, y), texts[k], fill=style.text, font=fnt)
    if title:
        draw.text(
            (round(0.08 * height * 0.5), round(0.08 * height * 0.4)),
            title,
            fill=style.text,
            font=fnt,
        )
    if label:
        tw, _ = text_size(draw, label, fnt)
        y = layout.text_top + rows * (2 if stagger else 1) * line_h
        draw.text(((w - tw) / 2, y), label, fill=style.text, font=fnt)
    return img, layout


def render_strip(
    clip: RenderClip,
    out: str | Path,
    *,
    every: int = 16,
    labels: LabelsLike = None,
    start: int = 0,
    title: str | None = None,
    label: str | None = None,
    height: int = 300,
) -> Path:
    """Write a frame strip of ``clip`` (every ``every``-th frame) to ``out`` (a ``.png``)."""
    out = Path(out)
    if output_kind(out) != "png":
        raise ConfigError(f"{out}: a frame strip is written as .png")
    img, _ = strip_image(
        clip, every=every, start=start, labels=labels, title=title, label=label, height=height
    )
    return write_png(out, img)
