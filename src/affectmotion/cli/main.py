"""The ``affectmotion`` command: one subcommand group per module in :mod:`affectmotion.cli`.

Every user error (:class:`~affectmotion.errors.AffectMotionError`) is printed as one line on
stderr and the command exits with status 2; there is no traceback for those.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from affectmotion import __version__
from affectmotion.errors import AffectMotionError

# Each module defines ``register(subparsers)``, which adds its subcommand(s) and sets
# ``func(args) -> int`` as the parser default.
COMMAND_MODULES = [
    "affectmotion.cli.data",
    "affectmotion.cli.train",
    "affectmotion.cli.seeds",
    "affectmotion.cli.generate",
    "affectmotion.cli.render",
    "affectmotion.cli.serve",
    "affectmotion.cli.view",
    "affectmotion.cli.evaluate",
    "affectmotion.cli.study",
    "affectmotion.cli.demo",
    "affectmotion.cli.reproduce",
]


def build_parser() -> argparse.ArgumentParser:
    """The ``affectmotion`` parser with every command's subparser."""
    parser = argparse.ArgumentParser(
        prog="affectmotion",
        description="Affect-expressive motion generation with Factored Conditional RBMs.",
    )
    parser.add_argument("--version", action="version", version=f"affectmotion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command ``argv`` (default: the process's arguments); the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except AffectMotionError as exc:
        print(f"affectmotion: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("affectmotion: interrupted", file=sys.stderr)
        return 130
