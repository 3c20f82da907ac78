"""Writing frames to GIF (Pillow) and MP4 (imageio + the imageio-ffmpeg wheel), atomically.

Frames come from a callable ``frame(k) -> PIL.Image`` and a count, so nothing holds a whole
video in memory except the GIF writer (which keeps palette images, one byte per pixel).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from affectmotion.atomic import atomic_write
from affectmotion.errors import ConfigError

VIDEO_SUFFIXES = (".gif", ".mp4")
IMAGE_SUFFIXES = (".png",)
OUTPUT_SUFFIXES = VIDEO_SUFFIXES + IMAGE_SUFFIXES

#: Output frame rate when a clip's own rate is higher than a GIF/MP4 should play (MoDa: 120).
DEFAULT_MAX_FPS = 60.0
DEFAULT_FALLBACK_FPS = 30.0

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


def frame_indices(n_frames: int, clip_fps: float, out_fps: float) -> np.ndarray:
    """Source frame for each output frame so the clip plays in real time at ``out_fps``."""
    if not (np.isfinite(out_fps) and out_fps > 0):
        raise ConfigError(f"fps must be positive, got {out_fps}")
    duration = n_frames / clip_fps
    n_out = max(1, int(np.floor(duration * out_fps + 1e-6)))
    idx = np.floor(np.arange(n_out) * (clip_fps / out_fps) + 1e-6).astype(np.int64)
    return np.minimum(idx, n_frames - 1)


def _readable(path: Path) -> None:
    """Give a finished output the usual permissions (temporary files are created 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    with contextlib.suppress(OSError):
        os.chmod(path, 0o666 & ~umask)


@contextlib.contextmanager
def _temp_path(out: Path) -> Iterator[Path]:
    """A temporary file next to ``out`` with the same suffix, renamed over ``out`` on success."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=out.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        _readable(Path(tmp))
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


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
    with _temp_path(out) as tmp:
        writer = imageio.get_writer(
            str(tmp),
            format="FFMPEG",
            mode="I",
            fps=round(float(fps), 4),
            codec="libx264",
            quality=7,
            pixelformat="yuv420p",
            macro_block_size=2,
            ffmpeg_log_level="error",
            output_params=["-preset", "veryfast"],
        )
        try:
            writer.append_data(np.asarray(first))
            bar.update(1)
            for k in range(1, n_frames):
                writer.append_data(np.asarray(frame(k)))
                bar.update(1)
        finally:
            writer.close()


def _write_gif(out: Path, frame: FrameFn, n_frames: int, fps: float, bar: tqdm) -> None:
    # One palette for the whole GIF, built from the first, middle and last frames, so colours
    # do not flicker and each frame is mapped without re-quantising.
    sample = [frame(k) for k in sorted({0, n_frames // 2, n_frames - 1})]
    w, h = sample[0].size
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
