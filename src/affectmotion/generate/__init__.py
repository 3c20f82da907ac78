"""Generation: affect schedules, seeding, the batched Gibbs sampler, live agents, and export.

from affectmotion.generate import Agent, constant, generate, transition
gen = generate(checkpoint, transition([0, -1], [0, 1], hold=60, frames=30), 300, rng=7)
agent = Agent(checkpoint, rng=7)
pose = agent.step(valence=0.5, arousal=1.0)
"""

from affectmotion.generate.agent import Agent, Crowd, Pose, Poses
from affectmotion.generate.export import (
    export_generation,
    generation_motions,
    output_paths,
    rows_to_motion,
    write_motion,
    write_rows,
)
from affectmotion.generate.sampler import Generation, Sampler, Streams, generate, stream_rngs
from affectmotion.generate.schedule import (
    Schedule,
    constant,
    context_array,
    keyframes,
    read_schedule,
    transition,
)
from affectmotion.generate.seeding import nearest_zone, pick_seed, seed_rows_from_motion

__all__ = [
    "Agent",
    "Crowd",
    "Generation",
    "Pose",
    "Poses",
    "Sampler",
    "Schedule",
    "Streams",
    "constant",
    "context_array",
    "export_generation",
    "generate",
    "generation_motions",
    "keyframes",
    "nearest_zone",
    "output_paths",
    "pick_seed",
    "read_schedule",
    "rows_to_motion",
    "seed_rows_from_motion",
    "stream_rngs",
    "transition",
    "write_motion",
    "write_rows",
]
