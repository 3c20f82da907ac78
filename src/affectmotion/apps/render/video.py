"""Writing frames to GIF (Pillow) and MP4 (imageio + the imageio-ffmpeg wheel), atomically.

Frames come from a callable ``frame(k) -> PIL.Image`` and a count, so nothing holds a whole
video in memory except the GIF writer (which keeps palette images, one byte per pixel).
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from affectmotion.atomic import atomic_path, atomic_write, output_error
from affectmotion.errors import ConfigError, OutputError

VIDEO_SUFFIXES = (".gif", ".mp4")
IMAGE_SUFFIXES = (".png",)
OUTPUT_SUFFIXES = VIDEO_SUFFIXES + IMAGE_SUFFIXES

#: Output frame rate when a clip's own rate is higher than a GIF/MP4 should play (MoDa: 120).
DEFAULT_MAX_FPS = 60.0
DEFAULT_FALLBACK_FPS = 30.0
#: Output frame rates allowed: more than a screen shows would only multiply the frames drawn.
MAX_FPS = 240.0
#: Most pixels a video frame may have a side (a grid of panels included).
MAX_SIDE = 8192
#: Most frames one video may have (an hour at 30 fps).
MAX_VIDEO_FRAMES = 108_000
#: Most memory the GIF writer may hold: its frames at one byte per pixel.
MAX_GIF_BYTES = 2 * 1024**3

#: Draws output frame ``k``.
FrameFn = Callable[[int], Image.Image]


def output_kind(out: str | Path) -> str:
    """``"gif"``, ``"mp4"`` or ``"png"`` from the suffix; :class:`ConfigError` otherwise."""
    suffix = Path(out).suffix.lower()
    if suffix not in OUTPUT_SUFFIXES:
        raise ConfigError(
            f"{out}: unsupported output type {suffix or '(none)'!r}; "
            f"expected one of {', '.join(OUTPUT_SUFFIXES)}"
        )
    return suffix[1:]


def default_fps(clip_fps: float) -> float:
    """Play a clip at its own rate up to 60 fps; faster captures (120 fps) are shown at 30."""
    return clip_fps if clip_fps <= DEFAULT_MAX_FPS + 1e-6 else DEFAULT_FALLBACK_FPS


def check_fps(fps: float, what: str = "--fps") -> float:
    """``fps`` as a float if it is a frame rate in (0, :data:`MAX_FPS`]; ConfigError otherwise."""
    try:
        value = float(fps)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a number of frames per second, got {fps!r}") from None
    if not (np.isfinite(value) and 0 < value <= MAX_FPS):
        raise ConfigError(f"{what} must be in (0, {MAX_FPS:g}] frames per second, got {fps}")
    return value


def check_video_frames(n_out: int, what: str = "the video") -> None:
    """ConfigError if a video would have more than :data:`MAX_VIDEO_FRAMES` frames."""
    if n_out > MAX_VIDEO_FRAMES:
        raise ConfigError(
            f"{what} would have {n_out} frames, more than the {MAX_VIDEO_FRAMES} allowed "
            "(an hour at 30 fps): render fewer --frames or a lower --fps"
        )


def frame_indices(n_frames: int, clip_fps: float, out_fps: float) -> np.ndarray:
    """Source frame for each output frame so the clip plays in real time at ``out_fps``
    (ConfigError for a rate outside (0, 240] or more than :data:`MAX_VIDEO_FRAMES` frames)."""
    out_fps = check_fps(out_fps)
    if not (np.isfinite(clip_fps) and clip_fps > 0):
        raise ConfigError(f"the clip's frame rate must be positive, got {clip_fps}")
    duration = n_frames / clip_fps
    n_float = np.floor(duration * out_fps + 1e-6)
    check_video_frames(int(min(n_float, 2**62)))
    n_out = max(1, int(n_float))
    idx = np.floor(np.arange(n_out) * (clip_fps / out_fps) + 1e-6).astype(np.int64)
    return np.minimum(idx, n_frames - 1)


def _readable(path: Path) -> None:
    """Give a finished output the usual permissions (temporary files are created 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    with contextlib.suppress(OSError):
        os.chmod(path, 0o666 & ~umask)


def write_video(
    out: str | Path,
    frame: FrameFn,
    n_frames: int,
    fps: float,
    *,
    progress: bool = True,
    desc: str = "render",
) -> Path:
    """Write ``n_frames`` frames to ``out`` (``.gif`` or ``.mp4``) at ``fps``; returns ``out``."""
    out = Path(out)
    kind = output_kind(out)
    if kind not in ("gif", "mp4"):
        raise ConfigError(f"{out}: a video needs a .gif or .mp4 name")
    if n_frames < 1:
        raise ConfigError(f"{out}: nothing to render (0 frames)")
    check_video_frames(n_frames, str(out))
    fps = check_fps(fps)
    bar = tqdm(total=n_frames, desc=f"{desc} {out.name}", unit="frame", disable=not progress)
    try:
        if kind == "mp4":
            _write_mp4(out, frame, n_frames, fps, bar)
        else:
            _write_gif(out, frame, n_frames, fps, bar)
    finally:
        bar.close()
    return out


def _write_mp4(out: Path, frame: FrameFn, n_frames: int, fps: float, bar: tqdm) -> None:
    import imageio.v2 as imageio

    first = frame(0)
    w, h = first.size
    assert not (w % 2 or h % 2), f"{out}: MP4 frames need even width and height, got {w}x{h}"
    with atomic_path(out) as tmp:
        writer = imageio.get_writer(
            str(tmp),
            format="FFMPEG",
            mode="I",
            fps=round(float(fps), 4),
            codec="libx264",
            quality=7,
            pixelformat="yuv420p",
            macro_block_size=2,
            ffmpeg_log_level="quiet",  # a failure is reported below, in one line
            output_params=["-preset", "veryfast"],
        )
        try:
            try:
                writer.append_data(np.asarray(first))
                bar.update(1)
                for k in range(1, n_frames):
                    writer.append_data(np.asarray(frame(k)))
                    bar.update(1)
            finally:
                writer.close()
        except (OSError, RuntimeError) as exc:
            raise _ffmpeg_failed(out, tmp, exc) from None


def _ffmpeg_failed(out: Path, tmp: Path, exc: Exception) -> OutputError:
    """ffmpeg stopped writing ``tmp`` (a broken pipe to it, or its error): the reason in one
    line, "no space left" when the folder's device is full."""
    with contextlib.suppress(OSError):
        st = os.statvfs(tmp.parent)
        if st.f_bavail * st.f_frsize < 1024**2:
            return output_error(out, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return OutputError(f"{out}: ffmpeg could not write the video ({first})")


def _write_gif(out: Path, frame: FrameFn, n_frames: int, fps: float, bar: tqdm) -> None:
    # One palette for the whole GIF, built from the first, middle and last frames, so colours
    # do not flicker and each frame is mapped without re-quantising.
    first = frame(0)
    w, h = first.size
    if n_frames * w * h > MAX_GIF_BYTES:
        raise ConfigError(
            f"{out}: a GIF of {n_frames} frames of {w}x{h} needs "
            f"{n_frames * w * h / 1024**3:.1f} GiB (at most {MAX_GIF_BYTES / 1024**3:g} GiB): "
            "render fewer --frames, a lower --fps or a smaller --size, or write .mp4"
        )
    sample = [first] + [frame(k) for k in sorted({n_frames // 2, n_frames - 1} - {0})]
    mosaic = Image.new("RGB", (w, h * len(sample)))
    for k, im in enumerate(sample):
        mosaic.paste(im, (0, k * h))
    palette = mosaic.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    frames = []
    for k in range(n_frames):
        im = sample[0] if k == 0 else frame(k)
        frames.append(im.quantize(palette=palette, dither=Image.Dither.NONE))
        bar.update(1)
    duration = max(20, round(1000.0 / fps))  # browsers treat delays under 20 ms as 100 ms
    with atomic_write(out, "wb") as f:
        frames[0].save(
            f,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=duration,
            loop=0,
            optimize=False,
            disposal=1,
        )
    _readable(out)


def write_png(out: str | Path, image: Image.Image) -> Path:
    """Save ``image`` to ``out`` (PNG) atomically."""
    out = Path(out)
    with atomic_write(out, "wb") as f:
        image.save(f, format="PNG", optimize=False)
    _readable(out)
    return out
