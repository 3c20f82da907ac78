"""Seed windows: the N recorded frames generation starts from, chosen per zone, and vetted.

The paper seeds generation with N recorded frames of the requested state; which frames is left
open. :func:`seed_windows` takes up to ``seeds_per_zone`` windows per zone, spread over that
zone's clips (and, with ``seed_balance``, shared equally among the values of a clip label, so a
recording set with 2 takes seeds a zone as often as one with 24); :func:`seed_candidates` does
so by a run's ``[data]`` settings.

Vetting (beyond the paper): which window matters where the model extrapolates. On the shipped
Bandai models every window from the first 4 s of ``dataset-1_walk_proud_002`` (hands at the
hips, head turned aside) runs down to a standstill at (+1.5, -1.5), while the zone's other
windows walk on there for ten minutes. :func:`vet_seeds` runs every window of a zone for a few
seconds at each probe state that zone seeds (the nine zone centres and the 3 x 3 grid at -1.5,
0, +1.5, each seeded by its nearest zone as :func:`~affectmotion.generate.seeding.nearest_zone`
picks it) and keeps the windows whose streams pass
:func:`~affectmotion.generate.quality.stability` at every one. A zone none of whose windows pass
keeps them all, and the result says so.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from affectmotion.corpus.clip import TIME_SCALE, Clip
from affectmotion.generate import quality
from affectmotion.generate.export import rows_to_motion
from affectmotion.generate.sampler import (
    DEFAULT_GIBBS,
    DEFAULT_GUARD,
    DEFAULT_INIT_NOISE,
    Sampler,
    stream_rngs,
)
from affectmotion.generate.schedule import constant, context_array
from affectmotion.generate.seeding import nearest_zone
from affectmotion.model.checkpoint import Checkpoint, SeedSet
from affectmotion.training.config import DataConfig
from affectmotion.training.dataset import TrainingSet


# -- choosing the windows ----------------------------------------------------------------------
def seed_windows(
    data: TrainingSet, per_zone: int, sets: Mapping[str, str | None] | None = None
) -> dict[str, SeedSet]:
    """Up to ``per_zone`` windows of N frames per zone of ``data``, spread over that zone's
    clips.

    ``sets`` names each clip's recording set (an actor, a dataset): a zone's windows are
    then shared equally among its sets, each share spread over that set's clips, so a set
    with 2 takes seeds a zone as often as one with 24. Clips not named share one set;
    without ``sets`` the zone is one set."""
    out: dict[str, SeedSet] = {}
    N = data.order
    for zn in data.zone_names:
        clips = [i for i, z in enumerate(data.zones) if (z or "-") == zn]
        by_set: dict[str, list[int]] = {}
        for i in clips:
            key = (sets or {}).get(data.names[i])
            by_set.setdefault("" if key is None else str(key), []).append(i)
        groups = [by_set[k] for k in sorted(by_set)]
        chosen = []
        for g, members in enumerate(groups):  # the remainder to the first sets
            share = per_zone // len(groups) + (g < per_zone % len(groups))
            chosen += _spread_windows(data, members, share)
        if not chosen:
            continue
        windows = np.stack([data.clip_rows(i)[s : s + N] for i, s in chosen])
        ctx = np.stack([data.coding.decode(data.clip_z(i)[s + N - 1]) for i, s in chosen])
        out[zn] = SeedSet(windows, ctx, [f"{data.names[i]}@{s}" for i, s in chosen])
    return out


def _spread_windows(data: TrainingSet, clips: list[int], n: int) -> list[tuple[int, int]]:
    """Up to ``n`` (clip, start) windows spread evenly over ``clips`` and within each."""
    N = data.order
    if n <= 0:
        return []
    cands = []
    for i in clips:
        length = int(data.starts[i + 1] - data.starts[i])
        if length >= N:
            k = max(1, math.ceil(n / len(clips)))
            for s in np.linspace(0, length - N, k).round().astype(int):
                cands.append((i, int(s)))
    if not cands:
        return []
    pick = np.linspace(0, len(cands) - 1, min(n, len(cands))).round().astype(int)
    return [cands[j] for j in dict.fromkeys(pick.tolist())]


def seed_candidates(
    train: TrainingSet, clips: Sequence[Clip], data: DataConfig
) -> dict[str, SeedSet]:
    """The seed windows of a training set by a run's ``[data]`` settings: ``seeds_per_zone``
    per zone, shared equally among the values of the clip label named by ``seed_balance``
    (e.g. ``dataset``: each recording set seeds a zone as often; empty: no balance)."""
    label = data.seed_balance
    sets = {c.name: c.labels.get(label) for c in clips} if label else None
    return seed_windows(train, data.seeds_per_zone, sets)


# -- vetting them ------------------------------------------------------------------------------
PROBE_LEVELS = ((-1.0, 0.0, 1.0), (-1.5, 0.0, 1.5))


def probe_states() -> list[tuple[float, float]]:
    """The (valence, arousal) states every seed window is tried at (those its zone seeds)."""
    return sorted({(v, a) for levels in PROBE_LEVELS for v in levels for a in levels})


@dataclass
class Vetting:
    """The kept seed windows and what was dropped: ``dropped[zone]`` lists ``(source, state)``
    for every failed probe; ``kept_all`` names the zones none of whose windows passed (kept
    unchanged); ``skipped`` says why nothing was vetted (empty when it was)."""

    seeds: dict[str, SeedSet]
    seconds: float
    candidates: dict[str, int] = field(default_factory=dict)  # windows tried per zone
    states: list[tuple[float, float]] = field(default_factory=list)  # the probe states
    dropped: dict[str, list[tuple[str, tuple[float, float]]]] = field(default_factory=dict)
    kept_all: list[str] = field(default_factory=list)
    skipped: str = ""

    def summary(self) -> dict:
        """A JSON-able record for the checkpoint's meta."""
        return {
            "seconds": self.seconds,
            "probe_states": [list(s) for s in self.states],
            "dropped": {
                z: [f"{src} at {_state(state)}" for src, state in d]
                for z, d in self.dropped.items()
            },
            "kept_all": list(self.kept_all),
            "skipped": self.skipped,
        }

    def lines(self) -> list[str]:
        """One printable line per zone, then the summary (:meth:`summary_line`)."""
        if self.skipped:
            return [f"seed windows not vetted: {self.skipped}"]
        out = []
        for zone, s in sorted(self.seeds.items()):
            by_source: dict[str, list[str]] = {}
            for src, state in self.dropped.get(zone, []):
                by_source.setdefault(src, []).append(_state(state))
            tried = self.candidates.get(zone, len(s))
            line = f"{zone}: {len(s)} of {tried} seed windows kept"
            if zone in self.kept_all:
                # nothing to choose between: no window walks on at every state (usual for a
                # small or briefly trained model), so the zone keeps its windows as trained
                line += " (as trained: none walks on at every state it seeds, none preferred)"
            elif by_source:
                line += "; dropped " + ", ".join(
                    f"{src} (stopped at {' and '.join(sts)})" for src, sts in by_source.items()
                )
            out.append(line)
        out.append(self.summary_line())
        return out

    def summary_line(self) -> str:
        """``seed vetting (10 s at 17 states): kept 16 of 16 windows in 9 zones; dropped none``,
        and how many zones kept their windows as trained (none preferred)."""
        if self.skipped:
            return f"seed windows not vetted: {self.skipped}"
        kept = sum(len(s) for s in self.seeds.values())
        tried = sum(self.candidates.get(z, len(s)) for z, s in self.seeds.items())
        dropped = {z: self.candidates.get(z, len(s)) - len(s) for z, s in self.seeds.items()}
        dropped = {z: n for z, n in dropped.items() if n}
        line = (
            f"seed vetting ({self.seconds:g} s at {_n(len(self.states), 'state')}): kept {kept} "
            f"of {_n(tried, 'window')} in {_n(len(self.seeds), 'zone')}; dropped "
        )
        line += f"{sum(dropped.values())} in {', '.join(sorted(dropped))}" if dropped else "none"
        if self.kept_all:
            line += f"; {_n(len(self.kept_all), 'zone')} kept as trained (none preferred)"
        return line


def _n(count: int, word: str) -> str:
    return f"{count} {word}" + ("" if count == 1 else "s")


def _state(state: tuple[float, float]) -> str:
    return f"({state[0]:+g}, {state[1]:+g})"


def recorded_clips(clips: Sequence[Clip], names: Sequence[str]) -> list[Clip]:
    """The recorded clips among ``names`` (time-scaled copies left out, as in the benchmarks)."""
    wanted = set(names)
    return [c for c in clips if c.name in wanted and TIME_SCALE not in c.labels]


def recorded_reference(clips: Sequence[Clip], names: Sequence[str]) -> quality.Reference:
    """The stability reference of the :func:`recorded_clips` among ``names``."""
    motions = [c.motion for c in recorded_clips(clips, names)]
    if not motions:
        raise ValueError("no recorded clip of the training set to take the reference from")
    return quality.reference(motions)


def vet_seeds(
    checkpoint: Checkpoint,
    reference: quality.Reference | None,
    candidates: Mapping[str, SeedSet] | None = None,
    seconds: float = DataConfig.vet_seconds,
    rng: int = 0,
    n_gibbs: int = DEFAULT_GIBBS,
    guard: float | None = DEFAULT_GUARD,
    states: Sequence[tuple[float, float]] | None = None,
    progress: bool = False,
) -> Vetting:
    """Keep the windows of ``candidates`` (default the checkpoint's seeds) whose streams stay
    bounded, walking and moving for ``seconds`` at every one of ``states`` (default
    :func:`probe_states`) their zone seeds; all probes run as one batch, stream ``i`` with
    child ``i`` of ``rng``. ``progress`` shows a bar over the frames generated, then one over
    the windows checked."""
    seeds = dict(candidates if candidates is not None else checkpoint.seeds)
    if seconds <= 0:
        return Vetting(seeds, 0.0, skipped="vetting switched off")
    if not {"valence", "arousal"} <= set(checkpoint.context.commanded):
        return Vetting(seeds, float(seconds), skipped="the context is not valence and arousal")
    if reference is None:
        raise ValueError("vetting seed windows needs the training reference")
    states = probe_states() if states is None else [tuple(map(float, s)) for s in states]
    ck = dataclasses.replace(checkpoint, seeds=seeds)
    frames = max(2, round(seconds * float(ck.representation.fps_)))
    N = int(ck.model.order)
    rows, contexts, tags = [], [], []  # tags: (zone, window, state)
    for state in states:
        values = context_array(ck, constant(*state), frames, 1)[0]
        zone = nearest_zone(ck, values[0])
        for k in range(len(seeds[zone])):
            rows.append(seeds[zone].windows[k, -N:])
            contexts.append(values)
            tags.append((zone, k, state))
    sampler = Sampler.for_checkpoint(ck, n_gibbs, DEFAULT_INIT_NOISE, guard)
    seed_rows = np.stack(rows).astype(np.float32)
    values = np.stack(contexts)
    streams = sampler.streams(seed_rows, stream_rngs(rng, len(rows)))
    z = np.asarray(ck.encode_context(values), dtype=np.float32)
    out = np.empty((len(rows), frames, sampler.n_visible), np.float32)
    what = f"vetting {len(rows)} seed probes"
    with np.errstate(all="ignore"):  # a diverging stream is a failed probe, not an error
        for t in tqdm(range(frames), what, unit="frame", disable=not progress, leave=False):
            out[:, t] = streams.step(z[:, t])  # as Streams.run, with this bar
    failed: dict[str, dict[int, list[tuple[float, float]]]] = {}
    checks = tqdm(tags, "checking seed probes", unit="probe", disable=not progress, leave=False)
    for i, (zone, k, state) in enumerate(checks):
        ok = bool(np.all(np.isfinite(out[i])))
        if ok:
            motion = rows_to_motion(ck, out[i], seed_rows[i, -1])
            ok = quality.stability(motion, reference).ok
        if not ok:
            failed.setdefault(zone, {}).setdefault(k, []).append(state)
    kept, dropped, kept_all = {}, {}, []
    for zone, s in seeds.items():
        bad = failed.get(zone, {})
        if bad:
            dropped[zone] = [(_source(s, k), st) for k in sorted(bad) for st in bad[k]]
        keep = [k for k in range(len(s)) if k not in bad]
        if not keep:
            kept_all.append(zone)
            keep = list(range(len(s)))
        kept[zone] = _subset(s, keep)
    counts = {zone: len(s) for zone, s in seeds.items()}
    return Vetting(kept, float(seconds), counts, states, dropped, kept_all)


def with_vetted_seeds(
    checkpoint: Checkpoint,
    clips: Sequence[Clip],
    seconds: float,
    candidates: Mapping[str, SeedSet] | None = None,
    progress: bool = False,
) -> tuple[Checkpoint, Vetting]:
    """``checkpoint`` with the windows of ``candidates`` (default its own seeds) it walks on
    from, tried for ``seconds`` (a run's ``[data] vet_seconds``) against the recorded ``clips``
    it was trained on; the record goes in ``meta.seed_vetting``."""
    seconds = float(seconds)
    names = checkpoint.meta.train_clips or [c.name for c in clips]
    reference = recorded_reference(clips, names) if seconds > 0 else None
    vetting = vet_seeds(checkpoint, reference, candidates, seconds, progress=progress)
    meta = dataclasses.replace(checkpoint.meta, seed_vetting=vetting.summary())
    return dataclasses.replace(checkpoint, seeds=vetting.seeds, meta=meta), vetting


def _source(s: SeedSet, k: int) -> str:
    return s.sources[k] if k < len(s.sources) else f"#{k}"


def _subset(s: SeedSet, keep: list[int]) -> SeedSet:
    if len(keep) == len(s):
        return s
    sources = [s.sources[k] for k in keep] if len(s.sources) == len(s) else []
    return SeedSet(s.windows[keep], s.context[keep], sources)
