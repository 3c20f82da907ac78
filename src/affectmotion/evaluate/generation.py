"""Evaluation sets generated from a checkpoint (or a baseline predictor): clips per zone and
transitions between zones, as corpus clips whose labels are the commanded affect.

Every generator draws its random numbers from generators spawned from the one it is given, so
an evaluation repeats exactly with the same ``--seed``. Baselines: ``repeat-last`` (the seed's
last frame forever), ``linear-ar`` (least squares on the checkpoint's training clips, with the
context as extra inputs) and, from their own checkpoint, the CRBM without gating and the MLP
(both through the project's sampler, the MLP with the same seed windows as the model).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from affectmotion.affect import zone_centre, zone_of
from affectmotion.corpus.clip import Clip
from affectmotion.errors import ConfigError
from affectmotion.evaluate.body import to_body
from affectmotion.evaluate.features import window_features
from affectmotion.evaluate.recogniser import AffectRecogniser
from affectmotion.generate.export import reference_bone_lengths, rows_to_motion
from affectmotion.generate.feet import clean_motions, foot_reference
from affectmotion.generate.sampler import DEFAULT_GIBBS, Sampler, generate
from affectmotion.generate.seeding import pick_seed
from affectmotion.generate.smoothing import Smoothing, smooth_rows
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion
from affectmotion.model.baselines import LinearAR, RepeatLast
from affectmotion.model.checkpoint import Checkpoint
from affectmotion.model.protocol import Predictor as RowModel
from affectmotion.representation import RootStart
from affectmotion.training.dataset import checkpoint_training_set


@dataclass
class GeneratedClip:
    """A generated motion with the affect it was commanded (duck-types corpus ``Clip``)."""

    motion: Motion | PointMotion
    labels: dict
    name: str
    group: str
    schedule: np.ndarray | None = None  # (T, L) commanded public context per frame

    @property
    def zone(self) -> str | None:
        v, a = self.labels.get("valence"), self.labels.get("arousal")
        return None if v is None or a is None else zone_of(v, a)


def _context_values(checkpoint: Checkpoint, valence: np.ndarray, arousal: np.ndarray) -> np.ndarray:
    """Public context ``(..., L)`` with valence/arousal set, implied dimensions (tempo) from
    their tables and any other dimension at 0."""
    names = list(checkpoint.context.names)
    for need in ("valence", "arousal"):
        if need not in names:
            raise ConfigError(
                f"the model's context ({', '.join(names)}) has no {need!r}: it cannot be "
                "evaluated for affect"
            )
    return checkpoint.context.from_affect(valence, arousal)


#: one random generator per stream
Rngs = Sequence[np.random.Generator]
#: what a predictor gives: rows (B, T, D), seed rows (B, N, D), each stream's root start
Output = tuple[np.ndarray, np.ndarray, list[RootStart | None]]


class Predictor:
    """Something that turns seed rows and a context into new rows for ``count`` streams."""

    name = "model"

    def run(self, checkpoint: Checkpoint, values: np.ndarray, rngs: Rngs, progress: bool) -> Output:
        """``values`` (B, T, L) public context -> (rows (B, T, D), seeds (B, N, D), starts)."""
        raise NotImplementedError

    def from_seeds(
        self, checkpoint: Checkpoint, values: np.ndarray, seeds: np.ndarray, rngs: Rngs
    ) -> np.ndarray:
        """Rows (B, T, D) for ``values`` (B, T, L) continuing the given ``seeds`` (B, N, D)."""
        raise NotImplementedError


class GibbsPredictor(Predictor):
    """The checkpoint's own model (FCRBM or CRBM) through the project's sampler."""

    def __init__(self, name: str = "generated", n_gibbs: int | None = None) -> None:
        self.name = name
        self.n_gibbs = n_gibbs

    def run(self, checkpoint: Checkpoint, values: np.ndarray, rngs: Rngs, progress: bool) -> Output:
        gen = generate(
            checkpoint,
            values,
            n_frames=values.shape[1],
            count=len(values),
            rng=list(rngs),
            n_gibbs=DEFAULT_GIBBS if self.n_gibbs is None else self.n_gibbs,
            progress=progress,
            smoothing="none",  # the sets are smoothed alike, in zone_set / transition_set
        )
        return gen.rows, gen.seed_rows, gen.starts

    def from_seeds(
        self, checkpoint: Checkpoint, values: np.ndarray, seeds: np.ndarray, rngs: Rngs
    ) -> np.ndarray:
        n_gibbs = DEFAULT_GIBBS if self.n_gibbs is None else self.n_gibbs
        sampler = Sampler.for_checkpoint(checkpoint, n_gibbs)
        return sampler.streams(seeds, list(rngs)).run(checkpoint.encode_context(values))


class RowPredictor(Predictor):
    """A baseline with ``generate(seed, context)`` (RepeatLast, LinearAR) seeded like the model."""

    def __init__(self, model: RowModel, name: str) -> None:
        self.model = model
        self.name = name

    def run(self, checkpoint: Checkpoint, values: np.ndarray, rngs: Rngs, progress: bool) -> Output:
        seeds = np.stack(
            [pick_seed(checkpoint, values[i, 0], rngs[i])[0] for i in range(len(values))]
        )
        return self.from_seeds(checkpoint, values, seeds, rngs), seeds, [None] * len(values)

    def from_seeds(
        self, checkpoint: Checkpoint, values: np.ndarray, seeds: np.ndarray, rngs: Rngs
    ) -> np.ndarray:
        z = checkpoint.encode_context(values)
        return np.asarray(self.model.generate(seeds, z), dtype=np.float32)


def linear_ar_baseline(checkpoint: Checkpoint, clips: Sequence[Clip]) -> RowPredictor:
    """Fit the linear autoregressive baseline on the checkpoint's training clips."""
    return RowPredictor(LinearAR.fit(checkpoint_training_set(checkpoint, clips)), "linear-ar")


def repeat_last_baseline(checkpoint: Checkpoint) -> RowPredictor:
    return RowPredictor(
        RepeatLast(int(checkpoint.model.order), int(checkpoint.model.n_visible)), "repeat-last"
    )


def same_draws(rng: np.random.Generator) -> np.random.Generator:
    """A new generator that spawns the same children ``rng`` spawned first (a fresh copy of its
    seed sequence): another model's set seeded with the same windows and stream draws."""
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):
        raise ValueError("the generator has no seed sequence to copy")
    copy = np.random.SeedSequence(seq.entropy, spawn_key=seq.spawn_key, pool_size=seq.pool_size)
    return np.random.Generator(type(rng.bit_generator)(copy))


def _motions(
    checkpoint: Checkpoint,
    rows: np.ndarray,
    seeds: np.ndarray,
    starts: Sequence[RootStart | None],
    names: Sequence[str],
    feet: bool = True,
) -> list[Motion | PointMotion]:
    """The clips' motions, with ``feet`` their feet planted as ``affectmotion generate`` writes
    them (:func:`~affectmotion.generate.feet.clean_motions`)."""
    out = []
    for i, name in enumerate(names):
        out.append(rows_to_motion(checkpoint, rows[i], seeds[i, -1], starts[i], name))
    if feet:
        ref = foot_reference(checkpoint)
        out, _ = clean_motions(out, ref, reference_bone_lengths(checkpoint))
    return out


def zone_set(
    checkpoint: Checkpoint,
    predictor: Predictor,
    zones: Sequence[str],
    per_zone: int,
    n_frames: int,
    rng: np.random.Generator,
    progress: bool = False,
    smoothing: Smoothing | str = "zero-phase",
    feet: bool = True,
) -> list[GeneratedClip]:
    """``per_zone`` clips of ``n_frames`` frames for every zone (constant commanded affect),
    every predictor's output made alike into what ``affectmotion generate`` writes: rows
    smoothed (``smoothing``) and, with ``feet``, feet planted."""
    if per_zone < 1 or n_frames < 1:
        raise ConfigError("need at least one clip per zone and one frame")
    zl = [z for z in zones for _ in range(per_zone)]
    v = np.array([zone_centre(z)[0] for z in zl], dtype=np.float32)
    a = np.array([zone_centre(z)[1] for z in zl], dtype=np.float32)
    values = _context_values(checkpoint, v, a)[:, None, :].repeat(n_frames, axis=1)
    rngs = rng.spawn(len(zl))
    # one batch per zone: streams sharing a context take the sampler's fast path, and every
    # stream's frames depend only on its own generator, so batching does not change them
    rows, seeds, starts = [], [], []
    for k in tqdm(range(len(zones)), f"{predictor.name}: zones", disable=not progress):
        sl = slice(k * per_zone, (k + 1) * per_zone)
        r, sd, st = predictor.run(checkpoint, values[sl], rngs[sl], False)
        rows.append(r)
        seeds.append(sd)
        starts += list(st)
    rows, seeds = np.concatenate(rows), np.concatenate(seeds)
    rows = smooth_rows(rows, seeds, checkpoint.fps, smoothing)
    names = [f"{predictor.name}_{z}_{i % per_zone:02d}" for i, z in enumerate(zl)]
    motions = _motions(checkpoint, rows, seeds, starts, names, feet)
    return [
        GeneratedClip(m, {"valence": float(v[i]), "arousal": float(a[i])}, names[i], predictor.name)
        for i, m in enumerate(motions)
    ]


def seed_pairs(
    checkpoint: Checkpoint,
    predictor: Predictor,
    zones: Sequence[str],
    pairs: int,
    n_frames: int,
    rng: np.random.Generator,
    smoothing: Smoothing | str = "zero-phase",
    feet: bool = True,
) -> list[GeneratedClip]:
    """``pairs`` pairs of clips per zone, the two of a pair continuing the same seed window
    with their own random draws (consecutive clips): how much a model varies from one start."""
    clips: list[GeneratedClip] = []
    for zone in zones:
        v, a = zone_centre(zone)
        values = _context_values(checkpoint, np.float32(v), np.float32(a))
        values = np.broadcast_to(values, (2, n_frames, values.shape[-1])).astype(np.float32)
        for k in range(pairs):
            g_seed, g_a, g_b = rng.spawn(3)
            seed = pick_seed(checkpoint, values[0, 0], g_seed)[0]
            seeds = np.stack([seed, seed]).astype(np.float32)
            rows = predictor.from_seeds(checkpoint, values, seeds, [g_a, g_b])
            rows = smooth_rows(rows, seeds, checkpoint.fps, smoothing)
            names = [f"{predictor.name}_{zone}_pair{k:02d}{s}" for s in "ab"]
            motions = _motions(checkpoint, rows, seeds, [None, None], names, feet)
            labels = {"valence": float(v), "arousal": float(a)}
            pair = zip(motions, names, strict=True)
            clips += [GeneratedClip(m, labels, n, predictor.name) for m, n in pair]
    return clips


def transition_set(
    checkpoint: Checkpoint,
    predictor: Predictor,
    transitions: Sequence[tuple[str, str]],
    per_transition: int,
    hold_s: float,
    ramp_s: float,
    after_s: float,
    rng: np.random.Generator,
    progress: bool = False,
    smoothing: Smoothing | str = "zero-phase",
    feet: bool = True,
) -> list[GeneratedClip]:
    """Clips whose commanded affect holds one zone, ramps to another, then holds it, for each
    (source zone, target zone) of ``transitions`` (named ``"SOURCE->TARGET"``), smoothed as
    ``smoothing`` says and, with ``feet``, their feet planted."""
    fps = checkpoint.fps
    hold, ramp, after = (round(x * fps) for x in (hold_s, ramp_s, after_s))
    n = hold + ramp + after
    t = np.arange(n)
    w = np.clip((t - hold + 1) / max(ramp, 1), 0.0, 1.0) if ramp else (t >= hold).astype(float)
    sched, names, labels = [], [], []
    for a, b in transitions:
        tname = f"{a}->{b}"
        va, vb = np.array(zone_centre(a)), np.array(zone_centre(b))
        path = va[None] * (1 - w[:, None]) + vb[None] * w[:, None]
        for k in range(per_transition):
            sched.append(path)
            names.append(f"{predictor.name}_{tname}_{k:02d}")
            labels.append(tname)
    sched = np.asarray(sched, dtype=np.float32)
    values = _context_values(checkpoint, sched[..., 0], sched[..., 1])
    rows, seeds, starts = predictor.run(checkpoint, values, rng.spawn(len(values)), progress)
    rows = smooth_rows(rows, seeds, checkpoint.fps, smoothing)
    motions = _motions(checkpoint, rows, seeds, starts, names, feet)
    return [
        GeneratedClip(
            m,
            {"valence": None, "arousal": None, "transition": labels[i]},
            names[i],
            predictor.name,
            sched[i],
        )
        for i, m in enumerate(motions)
    ]


def trajectory(
    recogniser: AffectRecogniser, clip: GeneratedClip, hop_s: float = 0.25
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Recognised valence/arousal over sliding windows of a clip, with the commanded values at
    the window centres: ``(times (W,), recognised (W, 2), commanded (W, 2))``."""
    body = to_body(clip.motion)
    window_s = float(recogniser.settings.get("window_s", 2.0))
    wf = window_features(body, window_s=window_s, hop_s=hop_s)
    if len(wf.values) == 0:
        raise ConfigError(f"{clip.name}: too short for a {window_s} s window")
    rec = recogniser.predict_values(wf.values)
    fps_in = float(clip.motion.fps)
    centres = wf.centres_s
    idx = np.clip(np.round(centres * fps_in).astype(int), 0, len(clip.schedule) - 1)
    return centres, rec, np.asarray(clip.schedule, float)[idx][:, :2]


def analyse_transitions(
    recogniser: AffectRecogniser,
    clips: Sequence[GeneratedClip],
    hold_s: float,
    ramp_s: float,
    progress: bool = False,
) -> list[dict]:
    """Per transition: the mean recognised trajectory (95% CI over streams) against the
    schedule, and its step response (lag, settling, overshoot) per dimension that changes."""
    from affectmotion.evaluate import metrics as M

    by_name: dict[str, list] = {}
    for c in tqdm(clips, "transition trajectories", disable=not progress, leave=False):
        by_name.setdefault(c.labels["transition"], []).append(trajectory(recogniser, c))
    out = []
    step_time = hold_s + ramp_s / 2.0
    for name, trajs in by_name.items():
        n = min(len(t[0]) for t in trajs)
        times = trajs[0][0][:n]
        rec = np.stack([t[1][:n] for t in trajs])  # (S, W, 2)
        cmd = trajs[0][2][:n]
        mean = rec.mean(axis=0)
        lo = np.zeros_like(mean)
        hi = np.zeros_like(mean)
        for w in range(n):
            for d in range(2):
                _, lo[w, d], hi[w, d] = M.mean_ci(rec[:, w, d])
        response = {}
        for d, dim in enumerate(("valence", "arousal")):
            if abs(cmd[-1, d] - cmd[0, d]) < 1e-6:
                continue
            response[dim] = M.step_response(times, mean[:, d], cmd[:, d], step_time).to_dict()
        out.append(
            {
                "name": name,
                "streams": len(trajs),
                "times": times.tolist(),
                "recognised_mean": mean.tolist(),
                "recognised_lo": lo.tolist(),
                "recognised_hi": hi.tolist(),
                "commanded": cmd.tolist(),
                "response": response,
            }
        )
    return out
