"""``affectmotion reproduce paper``: Section V of Alemi, Li & Pasquier (ACII 2015) rerun.

V.A expressivity (each zone generated from seeds of the same zone), V.B transitions (the four of
Fig. 5), V.C extrapolation (arousal beyond the recorded range), V.D validation (the study kit
prepared with 10 generated and 12 recorded clips; with no human raters at hand, the clips are
scored by automatic raters: affect recognisers trained on different subsets of the recordings,
analysed in the paper's form: means per level with 95% CI, Mann-Whitney U, Cronbach's alpha).
Every figure is written next to the paper's claim in ``report.md`` and ``report.json``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from affectmotion.affect import PAPER_TRANSITIONS, zone_centre
from affectmotion.apps.render import RenderClip, render_clips, render_strip
from affectmotion.apps.reproduce_report import report_markdown
from affectmotion.apps.study import stats
from affectmotion.atomic import atomic_write_text, ensure_dir
from affectmotion.corpus import Clip, load_corpus
from affectmotion.errors import ConfigError
from affectmotion.evaluate.body import DEFAULT_FPS
from affectmotion.evaluate.features import FEATURE_NAMES
from affectmotion.evaluate.generation import zone_set
from affectmotion.evaluate.protocols import baseline_predictors
from affectmotion.evaluate.recogniser import AffectRecogniser
from affectmotion.evaluate.scoring import build_reference
from affectmotion.evaluate.table import featurise
from affectmotion.generate import constant, generate, generation_motions, transition, write_motion
from affectmotion.generate.quality import per_second_variance
from affectmotion.generate.schedule import Schedule
from affectmotion.mocap.kinematics import walking_speed
from affectmotion.model.checkpoint import Checkpoint, load_checkpoint
from affectmotion.pretrained import LONG_TRAINED, resolve_model

N_RATERS = 5
#: V.D's study: 10 generated and 12 recorded clips, as the paper's
N_GENERATED, N_RECORDED = 10, 12
CORPUS = "bandai-walk"
RATER_SHARE = 0.8  # each automatic rater learns from 80% of the recorded clips
PAPER = {
    "V.A": "arousal is controlled well, valence to some extent; each zone is recognisable",
    "V.B": "smooth transitions by gradually changing the context",
    "V.C": "interpolation to unseen combinations and slight extrapolation (exaggeration)",
    "V.D": "15 raters, 10 generated and 12 recorded clips; generated clips rated like recorded "
    "ones (Mann-Whitney U not significant); Cronbach's alpha 0.89 (valence), 0.98 (arousal)",
}


def _rate(rec: AffectRecogniser, table, i: int) -> np.ndarray:
    rows = table.x[table.clip == i]
    return rec.rate_clip(rows)[0] if len(rows) else np.full(2, np.nan)


def _generated_clip(
    ckpt: Checkpoint,
    schedule: Schedule,
    frames: int,
    rng: np.random.Generator,
    name: str,
    labels: dict[str, float],
) -> Clip:
    gen = generate(ckpt, schedule, frames, rng=rng)
    return Clip(generation_motions(ckpt, gen, name=name)[0], dict(labels), name, "generated")


def _raters(ref, rng: np.random.Generator) -> list[AffectRecogniser]:
    """Automatic raters: recognisers fitted on different 80% subsets of the recorded clips."""
    table = ref.table
    raters = []
    for _ in range(N_RATERS):
        chosen = rng.choice(table.n_clips, round(RATER_SHARE * table.n_clips), replace=False)
        mask = np.isin(table.clip, chosen)
        rec = AffectRecogniser(
            feature_names=list(FEATURE_NAMES),
            settings={"window_s": table.window_s, "hop_s": table.hop_s, "fps": DEFAULT_FPS},
        )
        raters.append(rec.fit(table.x[mask], table.window_y[mask]))
    return raters


def reproduce_paper(
    data_root: str | Path | None,
    out_dir: str | Path,
    model: str | Path | None = None,
    seed: int = 0,
    clips_per_zone: int = 3,
    seconds: float = 8.0,
    study: bool = True,
    progress: bool = True,
    transition_model: str | Path | None = None,
) -> dict[str, Any]:
    """Run Section V and write ``report.json``, ``report.md`` and the files they refer to.
    ``transition_model`` is the checkpoint for V.B, which the paper trained longer (2000
    epochs): by default the shipped 2000-epoch model when ``model`` is not given, else
    ``model``."""
    check_clips_per_zone(clips_per_zone)
    out = Path(out_dir)
    ensure_dir(out)
    rng = np.random.default_rng(seed)
    model_path = resolve_model(model)
    ckpt = load_checkpoint(model_path)
    fps = ckpt.representation.fps_
    frames = round(seconds * fps)
    recorded = load_corpus(CORPUS, data_root, labelled_only=True, progress=progress)
    if len(recorded) < N_RECORDED:
        where = "the data root" if data_root is None else str(data_root)
        raise ConfigError(
            f"corpus {CORPUS} under {where}: {len(recorded)} labelled clips; V.D's validation "
            f"needs at least {N_RECORDED} recorded clips"
        )
    ref = build_reference(recorded, rng, CORPUS, progress=progress)
    rec = ref.recogniser
    report: dict[str, Any] = {"model": str(model_path), "seed": seed, "paper": PAPER}
    trans_ckpt = ckpt
    if transition_model is None and model is None:
        transition_model = LONG_TRAINED
    if transition_model is not None:
        trans_path = resolve_model(transition_model)
        trans_ckpt = load_checkpoint(trans_path)
        report["transition_model"] = str(trans_path)

    # V.A expressivity: every zone, seeded from the same zone (HVLA: from the nearest)
    zones = sorted(ckpt.seeds) + (["HVLA"] if "HVLA" not in ckpt.seeds else [])
    if len(zones) * clips_per_zone < N_GENERATED:
        raise ConfigError(
            f"{model_path}: {len(zones)} zones x --clips-per-zone {clips_per_zone} make fewer "
            f"than the {N_GENERATED} generated clips V.D needs; use --clips-per-zone "
            f"{-(-N_GENERATED // len(zones))} or more"
        )
    gen_clips: list[Clip] = []
    for zone in tqdm(zones, "V.A zones", disable=not progress):
        v, a = zone_centre(zone)
        for k in range(clips_per_zone):
            labels = {"valence": v, "arousal": a}
            gen_clips.append(
                _generated_clip(ckpt, constant(v, a), frames, rng, f"{zone}_{k}", labels)
            )
    table = featurise(gen_clips, progress=progress, desc="V.A features")
    rows = []
    for zone in zones:
        idx = [i for i, c in enumerate(gen_clips) if c.name.startswith(zone)]
        rated = np.array([_rate(rec, table, i) for i in idx])
        speed = float(np.mean([walking_speed(gen_clips[i].motion).mean() for i in idx]))
        rec_idx = [i for i, z in enumerate(ref.table.zones) if z == zone]
        rows.append(
            {
                "zone": zone,
                "commanded": list(zone_centre(zone)),
                "recognised_generated": np.nanmean(rated, axis=0).round(3).tolist(),
                "walking_speed_generated": round(speed, 1),
                "walking_speed_recorded": round(
                    float(np.mean([walking_speed(recorded[i].motion).mean() for i in rec_idx])), 1
                )
                if rec_idx
                else None,
            }
        )
    report["V.A"] = rows
    report["V.A_baselines"] = _baselines(
        model_path, ckpt, recorded, rec, zones, clips_per_zone, frames, seed, progress
    )
    grid = [c for c in gen_clips if c.name.endswith("_0")]
    render_clips(
        [RenderClip.from_motion(c.motion, title=c.name[:4]) for c in grid],
        out / "V.A_zones.png",
        grid="3x3" if len(grid) == 9 else None,
        progress=False,
    )

    # V.B transitions: hold 3 s, ramp 3 s, hold 4 s; the recognised state before and after
    hold, ramp, after = int(3 * fps), int(3 * fps), int(4 * fps)
    trans = []
    for src, dst in PAPER_TRANSITIONS:
        a, b = zone_centre(src), zone_centre(dst)
        name = f"{src}_to_{dst}"
        clip = _generated_clip(
            trans_ckpt, transition(a, b, hold, ramp), hold + ramp + after, rng, name, {}
        )
        m = clip.motion
        before = Clip(m.slice(0, hold), {}, name + "_before")
        late = Clip(m.slice(hold + ramp, m.n_frames), {}, name + "_after")
        t2 = featurise([before, late], desc="V.B features")
        r0, r1 = _rate(rec, t2, 0), _rate(rec, t2, 1)
        moved = np.sign(np.asarray(b) - np.asarray(a))
        trans.append(
            {
                "transition": name,
                "recognised_before": r0.round(3).tolist(),
                "recognised_after": r1.round(3).tolist(),
                "moves_the_right_way": bool(np.all((r1 - r0) * moved >= 0)),
                "speed_before": round(float(walking_speed(before.motion).mean()), 1),
                "speed_after": round(float(walking_speed(late.motion).mean()), 1),
                # the stillest second after the ramp against the mean second before it: near 0
                # when the pose freezes while the root keeps moving
                "stillest_after": round(
                    float(
                        per_second_variance(late.motion).min()
                        / max(per_second_variance(before.motion).mean(), 1e-12)
                    ),
                    3,
                ),
            }
        )
        write_motion(out / f"V.B_{name}.bvh", m, "bvh")
        ctx = np.array(transition(a, b, hold, ramp).values(m.n_frames))[:, :2]
        render_strip(RenderClip.from_motion(m, title=name), out / f"V.B_{name}.png", labels=ctx)
    report["V.B"] = trans

    # V.C extrapolation: arousal -1.5 .. 1.5 at neutral valence
    extra = []
    for arousal in np.linspace(-1.5, 1.5, 7):
        labels = {"valence": 0.0, "arousal": float(arousal)}
        clip = _generated_clip(
            ckpt, constant(0.0, arousal), frames, rng, f"a{arousal:+.1f}", labels
        )
        t3 = featurise([clip], desc="V.C features")
        extra.append(
            {
                "commanded_arousal": round(float(arousal), 2),
                "recognised": _rate(rec, t3, 0).round(3).tolist(),
                "walking_speed": round(float(walking_speed(clip.motion).mean()), 1),
            }
        )
    speeds = [e["walking_speed"] for e in extra]
    report["V.C"] = {
        "points": extra,
        "speed_monotonic_in_arousal": bool(np.all(np.diff(speeds) > 0)),
        "exaggerates_beyond_recorded": bool(speeds[-1] > speeds[-2] and speeds[0] < speeds[1]),
    }

    # V.D validation: 10 generated and 12 recorded clips, rated by automatic raters
    report["V.D"] = _validation(out, ckpt, gen_clips, recorded, ref, rng, study, progress)
    atomic_write_text(out / "report.json", json.dumps(report, indent=2))
    atomic_write_text(out / "report.md", report_markdown(report))
    return report


def _baselines(
    model_path: Path,
    ckpt: Checkpoint,
    recorded: Sequence[Clip],
    rec: AffectRecogniser,
    zones: Sequence[str],
    per_zone: int,
    frames: int,
    seed: int,
    progress: bool,
) -> dict[str, list[dict[str, Any]]]:
    """V.A for the model's baselines (repeat-last, linear AR, the shipped MLP for the default
    model), made as ``generate`` writes clips, from their own generator (``[seed, 5]``): per
    zone the recognised (valence, arousal) and the walking speed."""
    out = {}
    rng = np.random.default_rng([seed, 5])
    for pred, source in baseline_predictors(model_path, ckpt, recorded):
        clips = zone_set(source, pred, zones, per_zone, frames, rng.spawn(1)[0])
        table = featurise(clips, progress=progress, desc=f"V.A {pred.name} features")
        rows = []
        for zone in zones:
            idx = [i for i, c in enumerate(clips) if c.zone == zone]
            rated = np.array([_rate(rec, table, i) for i in idx])
            speed = float(np.mean([walking_speed(clips[i].motion).mean() for i in idx]))
            rows.append(
                {
                    "zone": zone,
                    "recognised": np.nanmean(rated, axis=0).round(3).tolist(),
                    "walking_speed": round(speed, 1),
                }
            )
        out[pred.name] = rows
    return out


def pick_recorded(recorded: Sequence[Clip], n: int, rng: np.random.Generator) -> list[int]:
    """Indices of ``n`` distinct clips of ``recorded``, round robin over their zones (in sorted
    order), each zone's clip drawn at random from those not yet picked."""
    if len(recorded) < n:
        raise ValueError(f"{n} clips cannot be picked from {len(recorded)}")
    by_zone: dict[str | None, list[int]] = {}
    for i, c in enumerate(recorded):
        by_zone.setdefault(c.zone, []).append(i)
    picks: list[int] = []
    while len(picks) < n:
        for z in sorted(by_zone, key=str):
            left = [i for i in by_zone[z] if i not in picks]
            if left and len(picks) < n:
                picks.append(int(rng.choice(left)))
    return picks


def _validation(
    out: Path,
    ckpt: Checkpoint,
    gen_clips: list[Clip],
    recorded: list[Clip],
    ref,
    rng: np.random.Generator,
    study: bool,
    progress: bool,
) -> dict[str, Any]:
    gen = [gen_clips[i] for i in rng.choice(len(gen_clips), N_GENERATED, replace=False)]
    rec_clips = [recorded[i] for i in pick_recorded(recorded, N_RECORDED, rng)]
    clips = rec_clips + gen
    kinds = ["recorded"] * len(rec_clips) + ["generated"] * len(gen)
    table = featurise(clips, desc="V.D features")
    raters = _raters(ref, rng)
    ratings = np.array([[_rate(r, table, i) for r in raters] for i in range(len(clips))])
    result: dict[str, Any] = {"n_raters": N_RATERS, "raters": "affect recognisers on 80% subsets"}
    for d, dim in enumerate(("valence", "arousal")):
        per_clip = np.nanmean(ratings[:, :, d], axis=1)
        rec_r = [per_clip[i] for i, k in enumerate(kinds) if k == "recorded"]
        gen_r = [per_clip[i] for i, k in enumerate(kinds) if k == "generated"]
        levels = {}
        for kind in ("recorded", "generated"):
            for lv in (-1.0, 0.0, 1.0):
                vals = [
                    per_clip[i]
                    for i, (c, k) in enumerate(zip(clips, kinds, strict=True))
                    if k == kind and float(c.labels[dim]) == lv
                ]
                if vals:
                    levels[f"{kind} {lv:+.0f}"] = stats.mean_ci(vals)
        result[dim] = {
            "mann_whitney": stats.mann_whitney(rec_r, gen_r),
            "cronbach_alpha": stats.cronbach_alpha(ratings[:, :, d]),
            "levels": levels,
        }
    if study:
        paths = []
        labels = {}
        from affectmotion.apps.study.labels import ClipLabel
        from affectmotion.apps.study.prepare import prepare_study

        for c, kind in zip(clips, kinds, strict=True):
            src = getattr(c.motion, "source", None)
            if kind == "generated" or src is None:
                src = write_motion(out / "V.D_clips" / f"{c.name}.bvh", c.motion, "bvh")
            p = Path(src).resolve()
            paths.append(p)
            labels[p] = ClipLabel(float(c.labels["valence"]), float(c.labels["arousal"]), kind)
        manifest = prepare_study(
            paths,
            out / "study",
            rng=rng,
            labels=labels,
            max_seconds=6.0,
            force=True,
            progress=progress,
        )
        result["study_dir"] = str(out / "study")
        result["study_clips"] = len(manifest.clips)
    return result


def check_clips_per_zone(n: int) -> int:
    """``n`` if it is a usable ``--clips-per-zone``: V.D draws 10 distinct generated clips from
    the zones' clips (9 zones: at least 2 each)."""
    if n < 2:
        raise ConfigError(f"--clips-per-zone must be >= 2 (V.D needs 10 generated clips), got {n}")
    return n
