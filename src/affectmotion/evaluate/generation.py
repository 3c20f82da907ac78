"""Evaluation sets generated from a checkpoint (or a baseline predictor): clips per zone and
transitions between zones, as corpus clips whose labels are the commanded affect.

Every generator draws its random numbers from generators spawned from the one it is given, so
an evaluation repeats exactly with the same ``--seed``. Baselines: ``repeat-last`` (the seed's
last frame forever), ``linear-ar`` (least squares on the checkpoint's training clips, with the
context as extra inputs) and, from their own checkpoint, the CRBM without gating.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from affectmotion.errors import ConfigError
from affectmotion.evaluate.features import DEFAULT_FPS, to_body, window_features

ZONE_ORDER = [f"{v}V{a}A" for v in "HNL" for a in "HNL"]
ZONE_VALUES = {
    z: ({"H": 1.0, "N": 0.0, "L": -1.0}[z[0]], {"H": 1.0, "N": 0.0, "L": -1.0}[z[2]])
    for z in ZONE_ORDER
}
#: (name, start zone, end zone): both dimensions, valence only, arousal only
DEFAULT_TRANSITIONS = (
    ("LVLA->HVHA", "LVLA", "HVHA"),
    ("HVHA->LVLA", "HVHA", "LVLA"),
    ("LVNA->HVNA", "LVNA", "HVNA"),
    ("NVLA->NVHA", "NVLA", "NVHA"),
)


@dataclass
class GeneratedClip:
    """A generated motion with the affect it was commanded (duck-types corpus ``Clip``)."""

    motion: Any
    labels: dict
    name: str
    group: str
    schedule: np.ndarray | None = None  # (T, L) commanded public context per frame

    @property
    def zone(self) -> str | None:
        from affectmotion.affect import zone_of

        v, a = self.labels.get("valence"), self.labels.get("arousal")
        return None if v is None or a is None else zone_of(v, a)


def _context_values(checkpoint: Any, valence: np.ndarray, arousal: np.ndarray) -> np.ndarray:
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


def _va(checkpoint: Any, values: np.ndarray) -> np.ndarray:
    names = list(checkpoint.context.names)
    return values[..., [names.index("valence"), names.index("arousal")]]


class Predictor:
    """Something that turns seed rows and a context into new rows for ``count`` streams."""

    name = "model"

    def run(
        self,
        checkpoint: Any,
        values: np.ndarray,
        rngs: Sequence[np.random.Generator],
        progress: bool,
    ) -> tuple[np.ndarray, np.ndarray, list]:
        """``values`` (B, T, L) public context -> (rows (B, T, D), seeds (B, N, D), starts)."""
        raise NotImplementedError


class GibbsPredictor(Predictor):
    """The checkpoint's own model (FCRBM or CRBM) through the project's sampler."""

    def __init__(self, name: str = "generated", n_gibbs: int | None = None) -> None:
        self.name = name
        self.n_gibbs = n_gibbs

    def run(
        self,
        checkpoint: Any,
        values: np.ndarray,
        rngs: Sequence[np.random.Generator],
        progress: bool,
    ) -> tuple[np.ndarray, np.ndarray, list]:
        from affectmotion.generate.sampler import DEFAULT_GIBBS, generate

        gen = generate(
            checkpoint,
            values,
            n_frames=values.shape[1],
            count=len(values),
            rng=list(rngs),
            n_gibbs=DEFAULT_GIBBS if self.n_gibbs is None else self.n_gibbs,
            progress=progress,
        )
        return gen.rows, gen.seed_rows, gen.starts


class RowPredictor(Predictor):
    """A baseline with ``generate(seed, context)`` (RepeatLast, LinearAR) seeded like the model."""

    def __init__(self, model: Any, name: str) -> None:
        self.model = model
        self.name = name

    def run(
        self,
        checkpoint: Any,
        values: np.ndarray,
        rngs: Sequence[np.random.Generator],
        progress: bool,
    ) -> tuple[np.ndarray, np.ndarray, list]:
        from affectmotion.generate.sampler import pick_seed

        seeds = np.stack(
            [pick_seed(checkpoint, values[i, 0], rngs[i])[0] for i in range(len(values))]
        )
        z = checkpoint.encode_context(values)
        rows = np.asarray(self.model.generate(seeds, z), dtype=np.float32)
        return rows, seeds, [None] * len(values)


def _checkpoint_training_set(checkpoint: Any, clips: Sequence) -> Any:
    """The TrainingSet of the checkpoint's training clips (all of ``clips`` if it names none),
    in its representation and order."""
    from affectmotion.training.dataset import prepare_data

    train_names = set(checkpoint.meta.get("train_clips", []))
    use = [c for c in clips if not train_names or c.name in train_names]
    if not use:
        raise ConfigError("none of the checkpoint's training clips is in the corpus given")
    prep = prepare_data(
        use,
        checkpoint.context,
        int(checkpoint.model.order),
        holdout=["none"],
        representation=checkpoint.representation,
    )
    return prep.train


def _train_config(checkpoint: Any, epochs: int | None) -> Any:
    """The checkpoint's training settings, with ``epochs`` instead of its own if given."""
    from affectmotion.training.trainer import TrainConfig

    cfg = dict(checkpoint.config.get("train", {}))
    if epochs is not None:
        cfg["epochs"] = int(epochs)
    return TrainConfig.from_dict(cfg)


def linear_ar_baseline(checkpoint: Any, clips: Sequence) -> RowPredictor:
    """Fit the linear autoregressive baseline on the checkpoint's training clips."""
    from affectmotion.model.baselines import LinearAR

    return RowPredictor(LinearAR.fit(_checkpoint_training_set(checkpoint, clips)), "linear-ar")


def repeat_last_baseline(checkpoint: Any) -> RowPredictor:
    from affectmotion.model.baselines import RepeatLast

    return RowPredictor(
        RepeatLast(int(checkpoint.model.order), int(checkpoint.model.n_visible)), "repeat-last"
    )


def _motions(
    checkpoint: Any,
    rows: np.ndarray,
    seeds: np.ndarray,
    starts: Sequence[Any],
    names: Sequence[str],
) -> list:
    from affectmotion.generate.export import rows_to_motion

    out = []
    for i, name in enumerate(names):
        out.append(rows_to_motion(checkpoint, rows[i], seeds[i, -1], starts[i], name))
    return out


def zone_set(
    checkpoint: Any,
    predictor: Predictor,
    zones: Sequence[str],
    per_zone: int,
    n_frames: int,
    rng: np.random.Generator,
    progress: bool = False,
) -> list[GeneratedClip]:
    """``per_zone`` clips of ``n_frames`` frames for every zone (constant commanded affect)."""
    if per_zone < 1 or n_frames < 1:
        raise ConfigError("need at least one clip per zone and one frame")
    zl = [z for z in zones for _ in range(per_zone)]
    v = np.array([ZONE_VALUES[z][0] for z in zl], dtype=np.float32)
    a = np.array([ZONE_VALUES[z][1] for z in zl], dtype=np.float32)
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
    names = [f"{predictor.name}_{z}_{i % per_zone:02d}" for i, z in enumerate(zl)]
    motions = _motions(checkpoint, rows, seeds, starts, names)
    return [
        GeneratedClip(m, {"valence": float(v[i]), "arousal": float(a[i])}, names[i], predictor.name)
        for i, m in enumerate(motions)
    ]


def transition_set(
    checkpoint: Any,
    predictor: Predictor,
    transitions: Sequence[tuple[str, str, str]],
    per_transition: int,
    hold_s: float,
    ramp_s: float,
    after_s: float,
    rng: np.random.Generator,
    progress: bool = False,
) -> list[GeneratedClip]:
    """Clips whose commanded affect holds one zone, ramps to another, then holds it."""
    fps = float(getattr(checkpoint.representation, "fps_", DEFAULT_FPS))
    hold, ramp, after = (round(x * fps) for x in (hold_s, ramp_s, after_s))
    n = hold + ramp + after
    t = np.arange(n)
    w = np.clip((t - hold + 1) / max(ramp, 1), 0.0, 1.0) if ramp else (t >= hold).astype(float)
    sched, names, labels = [], [], []
    for tname, a, b in transitions:
        va, vb = np.array(ZONE_VALUES[a]), np.array(ZONE_VALUES[b])
        path = va[None] * (1 - w[:, None]) + vb[None] * w[:, None]
        for k in range(per_transition):
            sched.append(path)
            names.append(f"{predictor.name}_{tname}_{k:02d}")
            labels.append(tname)
    sched = np.asarray(sched, dtype=np.float32)
    values = _context_values(checkpoint, sched[..., 0], sched[..., 1])
    rows, seeds, starts = predictor.run(checkpoint, values, rng.spawn(len(values)), progress)
    motions = _motions(checkpoint, rows, seeds, starts, names)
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
    recogniser: Any, clip: GeneratedClip, hop_s: float = 0.25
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
    recogniser: Any,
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


def train_without_zone(
    checkpoint: Any,
    clips: Sequence,
    zone: str,
    rng: np.random.Generator,
    epochs: int | None = None,
    progress: bool = False,
) -> Any:
    """A new model with the checkpoint's settings, trained on the corpus minus one zone."""
    from affectmotion.model.backend import get_backend
    from affectmotion.model.checkpoint import Checkpoint
    from affectmotion.model.fcrbm import FCRBM
    from affectmotion.training.dataset import prepare_data, seed_candidates
    from affectmotion.training.trainer import Trainer
    from affectmotion.training.vetting import with_vetted_seeds

    if zone not in ZONE_ORDER:
        raise ConfigError(f"--holdout-zone: {zone!r} is not a zone code ({', '.join(ZONE_ORDER)})")
    keep = [c for c in clips if c.zone is not None and c.zone != zone]
    if len(keep) == len([c for c in clips if c.zone is not None]):
        raise ConfigError(f"--holdout-zone {zone}: the corpus has no clip of that zone to hold out")
    tcfg = _train_config(checkpoint, epochs)
    model_cfg = checkpoint.model.config
    if getattr(checkpoint.model, "kind", "") != "fcrbm":
        raise ConfigError("--holdout-zone retrains the FCRBM; the model given is not one")
    rates = checkpoint.config.get("data", {}).get("time_scales") or ()
    coding, keep, meta = _kept_clips_and_coding(checkpoint.context, keep, rates)
    prep = prepare_data(keep, coding, int(model_cfg.order), holdout=["none"])
    model_cfg = dataclasses.replace(model_cfg, n_visible=prep.train.n_visible)
    model = FCRBM.init(model_cfg, rng, get_backend("numpy"))
    seeds = seed_candidates(prep.train, keep, checkpoint.config.get("data", {}))
    template = Checkpoint(
        model=model,
        representation=prep.representation,
        seeds=seeds,
        context=coding,
        config={**checkpoint.config, "train": tcfg.to_dict()},
        meta={
            "corpus": checkpoint.meta.get("corpus"),
            "train_clips": prep.train_clips,
            "heldout_zone": zone,
            "zone_frames": prep.train.zone_counts(),
            **meta,
        },
    )
    trainer = Trainer(model, prep.train, tcfg, rng, template=template, progress=progress)
    result = trainer.run()
    # the seed windows the new model walks on from, as ``affectmotion train`` keeps them
    return with_vetted_seeds(dataclasses.replace(template, model=result.model), keep)[0]


def _kept_clips_and_coding(coding: Any, keep: Sequence, rates: Sequence[float]) -> tuple:
    """The kept clips with their copies at the checkpoint's time scales, and, for a tempo
    model, relabelled on the kept clips' own tempo scale, the coding with their table (the
    held-out zone's tempo from the additive fit, not from its clips) and the scale for the new
    model's meta: nothing of the held-out zone leaks in. Otherwise the coding as it is."""
    from affectmotion.corpus.tempo import TEMPO, with_copies, with_tempo_table

    tempo = TEMPO in coding.implied
    clips = [
        dataclasses.replace(c, labels={k: x for k, x in c.labels.items() if k != TEMPO})
        for c in keep
    ]
    clips, scale = with_copies(clips, rates, tempo)
    if scale is None:
        return coding, clips, {}
    return with_tempo_table(coding, clips), clips, {"tempo_scale": scale.to_dict()}


def train_crbm_baseline(
    checkpoint: Any,
    clips: Sequence,
    rng: np.random.Generator,
    epochs: int,
    progress: bool = False,
) -> Any:
    """The CRBM without context gating (context only in the biases), trained by the project's
    Trainer on the checkpoint's training clips with its representation, hidden units, order
    and training settings (``epochs`` epochs), as a checkpoint sharing the model's seeds."""
    from affectmotion.model.baselines import CRBM, CRBMConfig
    from affectmotion.training.trainer import Trainer

    train = _checkpoint_training_set(checkpoint, clips)
    tcfg = _train_config(checkpoint, epochs)
    ccfg = CRBMConfig(
        n_visible=train.n_visible,
        n_context=checkpoint.context.n_inputs,
        n_hidden=int(checkpoint.model.n_hidden),
        order=int(checkpoint.model.order),
    )
    model = CRBM.init(ccfg, rng)
    result = Trainer(model, train, tcfg, rng, progress=progress).run()
    meta = {**checkpoint.meta, "baseline": "crbm", "epochs": int(epochs)}
    return dataclasses.replace(
        checkpoint,
        model=result.model,
        config={**checkpoint.config, "train": tcfg.to_dict()},
        meta=meta,
        train_state=None,
    )
