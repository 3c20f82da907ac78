"""The out-of-the-box demo: the nine zones, the paper's four transitions and an exaggerated pair,
generated from a checkpoint (the shipped one by default) and written as BVH, renders and an
``index.html`` that shows them all."""

from __future__ import annotations

import html
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from affectmotion.affect import PAPER_TRANSITIONS, ZONES, zone_centre
from affectmotion.apps.render import RenderClip, render_clips, render_strip
from affectmotion.apps.viewer.assets import motion_entry, page_markup, write_viewer
from affectmotion.atomic import atomic_write_text, ensure_dir
from affectmotion.generate import constant, generate, generation_motions, transition, write_motion
from affectmotion.model.checkpoint import Checkpoint, load_checkpoint
from affectmotion.pretrained import resolve_model


@dataclass
class DemoResult:
    """What the demo wrote: every file by section, and how long it took."""

    out_dir: Path
    bvh: list[Path] = field(default_factory=list)
    renders: list[Path] = field(default_factory=list)
    index: Path | None = None
    seconds: float = 0.0


def _fmt(v: float) -> str:
    return f"{v:+.1f}"


def run_demo(
    out_dir: str | Path,
    model: str | Path | None = None,
    frames: int = 180,
    transition_frames: int = 90,
    seed: int = 0,
    video: str = "mp4",
    progress: bool = True,
) -> DemoResult:
    """Generate and render the demo into ``out_dir``; returns the files written."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    for sub in ("zones", "transitions", "exaggeration"):
        ensure_dir(out / sub)
    ckpt = load_checkpoint(resolve_model(model))
    res = DemoResult(out)
    rng = np.random.default_rng(seed)
    sections: list[tuple[str, str, list[tuple[str, Path]]]] = []

    # 1. the nine zones, one clip each, in a 3x3 grid (valence rows high->low, arousal columns)
    zone_clips = []
    for zone in ZONES:
        v, a = zone_centre(zone)
        gen = generate(ckpt, constant(v, a), frames, rng=rng)
        motion = generation_motions(ckpt, gen, name=zone)[0]
        res.bvh.append(write_motion(out / "zones" / f"{zone}.bvh", motion, "bvh"))
        title = f"{zone} v={_fmt(v)} a={_fmt(a)}"
        zone_clips.append(RenderClip.from_motion(motion, title=title))
    grid_video = render_clips(zone_clips, out / f"zones_3x3.{video}", grid="3x3", progress=progress)
    grid_png = render_clips(zone_clips, out / "zones_3x3.png", grid="3x3", progress=False)
    res.renders += [grid_video, grid_png]
    sections.append(
        (
            "The nine affective zones",
            "Rows: valence high, neutral, low. Columns: arousal high, neutral, low. The HVLA "
            "zone (content, relaxed) has no recorded Bandai style: the model generalises to it.",
            [("video", grid_video), ("image", grid_png)],
        )
    )

    # 2. the paper's Fig. 5 transitions: hold, then ramp, then hold the new state
    hold = max(frames // 3, ckpt.model.order)
    total = hold + transition_frames + frames
    items: list[tuple[str, Path]] = []
    for src, dst in PAPER_TRANSITIONS:
        a, b = zone_centre(src), zone_centre(dst)
        sched = transition(a, b, hold=hold, frames=transition_frames)
        gen = generate(ckpt, sched, total, rng=rng)
        name = f"{src}_to_{dst}"
        motion = generation_motions(ckpt, gen, name=name)[0]
        res.bvh.append(write_motion(out / "transitions" / f"{name}.bvh", motion, "bvh"))
        clip = RenderClip.from_motion(motion, title=f"{src} -> {dst}")
        labels = gen.context[0][:, :2]
        strip = render_strip(clip, out / "transitions" / f"{name}.png", every=16, labels=labels)
        vid = render_clips([clip], out / "transitions" / f"{name}.{video}", progress=progress)
        res.renders += [strip, vid]
        items += [("image", strip), ("video", vid)]
    sections.append(
        (
            "Transitions (the paper's Fig. 5)",
            f"Each clip holds the first state for {hold} frames, ramps the context linearly "
            f"over {transition_frames} frames, then holds the new state; strips show every 16th "
            "frame with the commanded valence and arousal under each pose.",
            items,
        )
    )

    # 3. exaggeration: arousal beyond the recorded range, at neutral valence
    ex_clips = []
    for arousal in (-1.5, 1.5):
        gen = generate(ckpt, constant(0.0, arousal), frames, rng=rng)
        name = f"arousal_{'low' if arousal < 0 else 'high'}_1.5"
        motion = generation_motions(ckpt, gen, name=name)[0]
        res.bvh.append(write_motion(out / "exaggeration" / f"{name}.bvh", motion, "bvh"))
        ex_clips.append(RenderClip.from_motion(motion, title=f"v=+0.0 a={_fmt(arousal)}"))
    ex_video = render_clips(ex_clips, out / "exaggeration" / f"pair.{video}", progress=progress)
    ex_png = render_clips(ex_clips, out / "exaggeration" / "pair.png", progress=False)
    res.renders += [ex_video, ex_png]
    sections.append(
        (
            "Exaggeration",
            "Arousal -1.5 and +1.5, beyond the recorded -1 and +1 (the paper's extrapolation).",
            [("video", ex_video), ("image", ex_png)],
        )
    )
    res.index = write_index(out, ckpt, sections, model)
    res.seconds = time.perf_counter() - t0
    return res


def write_index(
    out: Path,
    ckpt: Checkpoint,
    sections: list[tuple[str, str, list[tuple[str, Path]]]],
    model: str | Path | None,
) -> Path:
    """A self-explanatory page that plays every BVH in the 3-D viewer (a static copy in
    ``viewer/``, which works from ``file://``), shows every render and links every BVH."""
    bvh = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.bvh"))
    write_viewer(out / "viewer", [motion_entry(out / b, name=b) for b in bvh])
    parts = [
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>",
        "<title>affectmotion demo</title><style>body{font-family:system-ui,sans-serif;"
        "max-width:1100px;margin:2em auto;padding:0 1em;color:#222}img,video{max-width:100%;"
        "border:1px solid #ddd;margin:.5em 0}code{background:#f3f3f3;padding:0 .2em}</style>",
        "</head><body><h1>affectmotion demo</h1>",
        f"<p>Model: <code>{html.escape(str(model or 'the shipped pretrained model'))}</code> "
        f"({ckpt.model.n_visible} dimensions, {ckpt.model.n_hidden} hidden units, "
        f"{ckpt.model.config.n_factors} factors, order {ckpt.model.order}). Valence and "
        "arousal are in [-1, 1]; every clip is also written as BVH (opens in Blender and "
        "three.js).</p>",
        "<h2>Every clip in 3-D</h2><p>Pick a clip under the view; drag to orbit, wheel to zoom, "
        "right-drag to pan.</p>",
        page_markup("viewer/"),
    ]
    for title, text, items in sections:
        parts.append(f"<h2>{html.escape(title)}</h2><p>{html.escape(text)}</p>")
        for kind, path in items:
            rel = html.escape(path.relative_to(out).as_posix())
            if kind == "video":
                parts.append(f"<video src='{rel}' controls loop muted autoplay></video>")
            else:
                parts.append(f"<img src='{rel}' alt='{rel}'>")
    parts.append("<h2>BVH files</h2><ul>")
    parts += [f"<li><a href='{html.escape(b)}'>{html.escape(b)}</a></li>" for b in bvh]
    parts.append(
        "</ul><p>Motion data: Bandai-Namco-Research-Motiondataset (CC BY-NC 4.0), Kobayashi et "
        "al. 2023, arXiv:2306.08861. Non-commercial use only.</p></body></html>"
    )
    path = out / "index.html"
    atomic_write_text(path, "\n".join(parts))
    return path
