"""The ``affectmotion`` command line: argparse only; each command calls one library function."""

from affectmotion.cli.main import main

__all__ = ["main"]
