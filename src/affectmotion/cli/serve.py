"""``affectmotion serve``: the live browser view of an agent you steer with an affect pad."""

from __future__ import annotations

import argparse
import math

from affectmotion.cli.common import Subparsers, add_command, add_model_option, load_model
from affectmotion.errors import ConfigError

EPILOG = """\
examples:
  affectmotion serve --model runs/bandai/model.npz
  affectmotion serve --model model.npz --port 8000 --fps 30
  affectmotion serve                      # the pretrained model, if installed
  affectmotion serve --model bandai-locomotion   # movement buttons (walk, run, side steps...)
Open the printed address in a browser; every browser tab gets its own agent.
"""
BLAS_HELP = (
    "OpenBLAS threads for the model's small matrix products (default 1, the fastest here; 0 "
    "leaves the library's default)"
)


def register(subparsers: Subparsers) -> None:
    help_ = "live web page: a character walks, steered by a valence/arousal pad"
    p = add_command(subparsers, "serve", run, help=help_, epilog=EPILOG)
    add_model_option(p)
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8766, help="port (default 8766; 0 picks a free one)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second per agent (30)")
    p.add_argument("--gibbs", type=int, help="Gibbs steps per frame (default: the agent's, 30)")
    p.add_argument("--max-clients", type=int, default=32, help="most browsers at once (32)")
    p.add_argument("--seed", type=int, help="random seed (agents differ, runs repeat)")
    p.add_argument("--blas-threads", type=int, default=1, help=BLAS_HELP)


def run(args: argparse.Namespace) -> int:
    """Serve a local web page where a character walks live, generated frame by frame by the model's
    agent; a 2-D affect pad (valence x arousal, with the circumplex emotion words) steers it, a
    turn control turns it and, for a model with a movement context, buttons pick the movement.
    Frames stream over a WebSocket; several browsers can watch at once, each with its own agent.
    Drop a BVH file on the page to play it."""
    if not (math.isfinite(args.fps) and 1.0 <= args.fps <= 240.0):
        raise ConfigError(f"--fps {args.fps}: use a rate between 1 and 240 frames per second")
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port {args.port}: not a TCP port (0-65535)")
    if args.max_clients < 1:
        raise ConfigError(f"--max-clients {args.max_clients}: must be at least 1")
    if args.gibbs is not None and args.gibbs < 0:
        raise ConfigError(f"--gibbs {args.gibbs}: must be >= 0")
    if args.blas_threads < 0:
        raise ConfigError(f"--blas-threads {args.blas_threads}: must be >= 0")
    path, checkpoint = load_model(args.model)

    from affectmotion.apps.web.server import run_server
    from affectmotion.apps.web.session import Hub

    if args.blas_threads:
        from affectmotion.apps.web.threads import limit_blas_threads

        limit_blas_threads(args.blas_threads)
    hub = Hub(
        checkpoint,
        fps=args.fps,
        max_clients=args.max_clients,
        seed=args.seed,
        n_gibbs=args.gibbs,
        name=path.name,
    )
    print(
        f"model {path} ({hub.describe()}); {args.fps:g} fps per agent, "
        f"up to {args.max_clients} browsers",
        flush=True,
    )
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(
            f"note: listening on {args.host}, beyond this machine: anyone who can reach it can "
            "steer agents and upload files",
            flush=True,
        )
    run_server(hub, host=args.host, port=args.port)
    return 0
