"""``affectmotion serve``: the live browser view of an agent you steer with an affect pad."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from affectmotion.errors import CheckpointError, ConfigError

EPILOG = """\
examples:
  affectmotion serve --model runs/bandai/model.npz
  affectmotion serve --model model.npz --port 8000 --fps 30
  affectmotion serve                      # the pretrained model, if installed
Open the printed address in a browser; every browser tab gets its own agent.
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "serve",
        help="live web page: a character walks, steered by a valence/arousal pad",
        description=(
            "Serve a local web page where a character walks live, generated frame by frame by "
            "the model's agent; a 2-D affect pad (valence x arousal, with the circumplex emotion "
            "words) steers it. Frames stream over a WebSocket; several browsers can watch at "
            "once, each with its own agent. Drop a BVH file on the page to play it."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--model", help="checkpoint (default: the pretrained model, if installed)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8766, help="port (default 8766; 0 picks a free one)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second per agent (30)")
    p.add_argument("--gibbs", type=int, help="Gibbs steps per frame (default: the agent's, 30)")
    p.add_argument("--max-clients", type=int, default=32, help="most browsers at once (32)")
    p.add_argument("--seed", type=int, help="random seed (agents differ, runs repeat)")
    p.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        help="OpenBLAS threads for the model's small matrix products (default 1, the fastest "
        "here; 0 leaves the library's default)",
    )
    p.set_defaults(func=run)


def model_path(arg: str | None) -> Path:
    """The checkpoint to serve: ``--model`` or the pretrained default (clear error if absent)."""
    from affectmotion.pretrained import resolve_model

    path = resolve_model(arg)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file (--model)")
    return path


def run(args: argparse.Namespace) -> int:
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
    path = model_path(args.model)

    from affectmotion.apps.web.server import run_server
    from affectmotion.apps.web.session import Hub
    from affectmotion.model.checkpoint import load_checkpoint

    checkpoint = load_checkpoint(path)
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
