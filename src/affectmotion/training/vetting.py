"""Seed windows the model walks on from (beyond the paper).

The paper seeds generation with N recorded frames of the requested state; which frames is left
open, and it matters where the model extrapolates. On the shipped Bandai models every window
from the first 4 s of ``dataset-1_walk_proud_002`` (hands at the hips, head turned aside) runs
down to a standstill at (+1.5, -1.5), while the zone's other windows walk on there for ten
minutes. :func:`vet_seeds` runs every window of a zone for a few seconds at each probe state
that zone seeds (the nine zone centres and the 3 x 3 grid at -1.5, 0, +1.5, each seeded by its
nearest zone as :func:`~affectmotion.generate.sampler.nearest_zone` picks it) and keeps the
windows whose streams pass :func:`~affectmotion.generate.quality.stability` at every one. A zone
none of whose windows pass keeps them all, and the result says so.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from affectmotion.generate import quality
from affectmotion.generate.export import rows_to_motion
from affectmotion.generate.sampler import (
    DEFAULT_GIBBS,
    DEFAULT_GUARD,
    DEFAULT_INIT_NOISE,
    Sampler,
    context_array,
    nearest_zone,
    stream_rngs,
)
from affectmotion.generate.schedule import constant
from affectmotion.model.checkpoint import SeedSet

PROBE_SECONDS = 10.0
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
        """One printable line per zone."""
        if self.skipped:
            return [f"seed windows not vetted: {self.skipped}"]
        out = []
        for zone, s in sorted(self.seeds.items()):
            by_source: dict[str, list[str]] = {}
            for src, state in self.dropped.get(zone, []):
                by_source.setdefault(src, []).append(_state(state))
            tried = self.candidates.get(zone, len(s))
            if zone in self.kept_all:
                states = sorted({st for sts in by_source.values() for st in sts})
                out.append(
                    f"{zone}: none of the {tried} seed windows kept walking at "
                    f"{', '.join(states)}, so all are kept"
                )
                continue
            line = f"{zone}: {len(s)} of {tried} seed windows kept"
            if by_source:
                line += "; dropped " + ", ".join(
                    f"{src} (stopped at {' and '.join(sts)})" for src, sts in by_source.items()
                )
            out.append(line)
        return out


def _state(state: tuple[float, float]) -> str:
    return f"({state[0]:+g}, {state[1]:+g})"


def recorded_reference(clips: Sequence[Any], names: Sequence[str]) -> quality.Reference:
    """The stability reference of the recorded clips among ``names`` (time-scaled copies left
    out, as in the benchmarks)."""
    from affectmotion.corpus.clip import TIME_SCALE

    wanted = set(names)
    motions = [c.motion for c in clips if c.name in wanted and TIME_SCALE not in c.labels]
    if not motions:
        raise ValueError("no recorded clip of the training set to take the reference from")
    return quality.reference(motions)


def vet_seeds(
    checkpoint: Any,
    reference: quality.Reference | None,
    candidates: Mapping[str, SeedSet] | None = None,
    seconds: float = PROBE_SECONDS,
    rng: int = 0,
    n_gibbs: int = DEFAULT_GIBBS,
    guard: float | None = DEFAULT_GUARD,
    states: Sequence[tuple[float, float]] | None = None,
) -> Vetting:
    """Keep the windows of ``candidates`` (default the checkpoint's seeds) whose streams stay
    bounded, walking and moving for ``seconds`` at every one of ``states`` (default
    :func:`probe_states`) their zone seeds; all probes run as one batch, stream ``i`` with
    child ``i`` of ``rng``."""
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
    with np.errstate(all="ignore"):  # a diverging stream is a failed probe, not an error
        out = sampler.streams(seed_rows, stream_rngs(rng, len(rows))).run(ck.encode_context(values))
    failed: dict[str, dict[int, list[tuple[float, float]]]] = {}
    for i, (zone, k, state) in enumerate(tags):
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
    checkpoint: Any,
    clips: Sequence[Any],
    candidates: Mapping[str, SeedSet] | None = None,
    seconds: float | None = None,
) -> tuple[Any, Vetting]:
    """``checkpoint`` with the windows of ``candidates`` (default its own seeds) it walks on
    from, tried for ``seconds`` (default its ``[data] vet_seconds``, else
    :data:`PROBE_SECONDS`) against the recorded ``clips`` it was trained on; the record goes in
    ``meta.seed_vetting``."""
    if seconds is None:
        seconds = checkpoint.config.get("data", {}).get("vet_seconds", PROBE_SECONDS)
    seconds = float(seconds)
    names = checkpoint.meta.get("train_clips") or [c.name for c in clips]
    reference = recorded_reference(clips, names) if seconds > 0 else None
    vetting = vet_seeds(checkpoint, reference, candidates, seconds)
    meta = {**checkpoint.meta, "seed_vetting": vetting.summary()}
    return dataclasses.replace(checkpoint, seeds=vetting.seeds, meta=meta), vetting


def _source(s: SeedSet, k: int) -> str:
    return s.sources[k] if k < len(s.sources) else f"#{k}"


def _subset(s: SeedSet, keep: list[int]) -> SeedSet:
    if len(keep) == len(s):
        return s
    sources = [s.sources[k] for k in keep] if len(s.sources) == len(s) else []
    return SeedSet(s.windows[keep], s.context[keep], sources)
