"""``affectmotion view``: BVH, position CSV and glTF files in the 3-D viewer (a local page)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from affectmotion.cli.common import Subparsers, add_command
from affectmotion.errors import ConfigError

EPILOG = """\
examples:
  affectmotion view walk.bvh
  affectmotion view affectmotion-demo/zones/*.bvh --port 8000
  affectmotion view generated.csv --skel moda.skel --no-browser
  affectmotion view walk.glb walk.bvh          # glTF is posed by three.js itself
Drag to orbit, wheel to zoom, right-drag to pan; pick a file in the list under the view.
"""


def register(subparsers: Subparsers) -> None:
    help_ = "play BVH / position CSV / glTF files in a 3-D viewer in the browser"
    p = add_command(subparsers, "view", run, help=help_, epilog=EPILOG)
    p.add_argument(
        "inputs", nargs="+", metavar="FILE", help="BVH, position CSV or glTF (.glb/.gltf) files"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8767, help="port (default 8767; 0 picks a free one)")
    p.add_argument("--no-browser", action="store_true", help="print the address, open no browser")
    p.add_argument(
        "--skel",
        metavar="FILE",
        help="bone graph (.skel) of position CSVs (default: the sidecar's, else the one beside)",
    )
    p.add_argument(
        "--fps", type=float, help="frame rate of position CSVs that state none (default 120)"
    )


def run(args: argparse.Namespace) -> int:
    """Read every file (a file it cannot read is a one-line error before anything is served),
    then serve the viewer page for them and open it in the browser."""
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port {args.port}: not a TCP port (0-65535)")
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise ConfigError(f"--fps {args.fps}: use a positive frame rate")

    from affectmotion.apps.viewer.assets import motion_entry
    from affectmotion.apps.viewer.server import run_viewer

    paths = [Path(p) for p in args.inputs]
    names = [p.name for p in paths]
    unique = len(set(names)) == len(names)
    entries = [
        motion_entry(p, name if unique else str(p), skeleton=args.skel, fps=args.fps)
        for p, name in zip(paths, names, strict=True)
    ]
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"note: listening on {args.host}: anyone who can reach it can see these files")
    run_viewer(entries, host=args.host, port=args.port, open_browser=not args.no_browser)
    return 0
