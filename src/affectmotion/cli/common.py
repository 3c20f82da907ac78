"""What the subcommands share: adding a command, the common options, finding the checkpoint.

Every command module defines ``register(subparsers)``, which calls :func:`add_command` and adds
its options; the options several commands take (``--model``, ``--data``, ``--out``,
``--seed``, ``--quiet``) come from the ``add_*_option`` helpers so that they read the same
everywhere. Library imports stay inside functions: ``affectmotion --help`` must stay fast.
"""

from __future__ import annotations

import argparse
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from affectmotion.errors import CheckpointError

if TYPE_CHECKING:
    from affectmotion.model.checkpoint import Checkpoint

#: What ``ArgumentParser.add_subparsers`` returns (argparse names the class privately).
Subparsers = argparse._SubParsersAction
#: A command's action: the parsed arguments in, the exit status out.
Run = Callable[[argparse.Namespace], int]

MODEL_HELP = "checkpoint file, or a shipped model: {models}"
DATA_HELP = "data root (default: $AFFECTMOTION_DATA or ../shared/data)"


def add_command(
    subparsers: Subparsers,
    name: str,
    run: Run,
    *,
    help: str,
    description: str | None = None,
    epilog: str | None = None,
) -> argparse.ArgumentParser:
    """Add the subcommand ``name`` that calls ``run``; its ``description`` is by default
    ``run``'s docstring, and an ``epilog`` (examples) is printed with its line breaks kept."""
    parser = subparsers.add_parser(
        name,
        help=help,
        description=inspect.getdoc(run) if description is None else description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter if epilog else argparse.HelpFormatter,
    )
    parser.set_defaults(func=run)
    return parser


def add_model_option(
    parser: argparse.ArgumentParser, help: str = MODEL_HELP, required: bool = False
) -> None:
    """``--model M``: a checkpoint file or a shipped model's name; None for the default. The
    shipped models are listed from :data:`affectmotion.pretrained.MODELS` where ``help`` says
    ``{models}`` (the default marked unless ``required``)."""
    from affectmotion.pretrained import model_names

    text = help.replace("{models}", model_names(mark_default=not required))
    parser.add_argument("--model", metavar="M", default=None, required=required, help=text)


def add_data_option(parser: argparse.ArgumentParser, help: str = DATA_HELP) -> None:
    """``--data DIR``: the mocap data root."""
    parser.add_argument("--data", metavar="DIR", default=None, help=help)


def add_out_option(
    parser: argparse.ArgumentParser, help: str, default: str | None = None, metavar: str = "OUT"
) -> None:
    """``--out``: required unless a ``default`` is given."""
    parser.add_argument(
        "--out", required=default is None, default=default, metavar=metavar, help=help
    )


def add_seed_option(parser: argparse.ArgumentParser, default: int | None, help: str) -> None:
    """``--seed N``: the random seed."""
    parser.add_argument("--seed", type=int, default=default, help=help)


def add_quiet_option(parser: argparse.ArgumentParser, help: str = "no progress bars") -> None:
    """``--quiet``: no progress output."""
    parser.add_argument("--quiet", action="store_true", help=help)


def add_manifest_options(parser: argparse.ArgumentParser) -> None:
    """``--allow-outside-paths``, ``--allow-duplicates``: relax a CSV manifest's rules (files
    inside its folder, each listed once); as ``allow_outside``, ``allow_duplicates``."""
    parser.add_argument(
        "--allow-outside-paths",
        dest="allow_outside",
        action="store_true",
        help="let a manifest list files outside its folder (../, absolute paths, symlinks out)",
    )
    parser.add_argument(
        "--allow-duplicates",
        dest="allow_duplicates",
        action="store_true",
        help="let a manifest list the same file more than once",
    )


def options(args: argparse.Namespace, *names: str) -> dict[str, object]:
    """The options ``names`` of ``args`` as keyword arguments, for a library call whose
    parameters are named as the options are."""
    return {name: getattr(args, name) for name in names}


def checkpoint_path(model: str | None) -> Path:
    """The checkpoint a ``--model`` argument names: a file, a shipped model's name, or (None)
    the shipped default; a clear error when that file does not exist."""
    from affectmotion.pretrained import model_names, resolve_model

    path = resolve_model(model)
    if not path.is_file():
        raise CheckpointError(
            f"{path}: no such checkpoint file (--model: a checkpoint file, or a shipped model: "
            f"{model_names()})"
        )
    return path


def load_model(model: str | None) -> tuple[Path, Checkpoint]:
    """The checkpoint a ``--model`` argument names (see :func:`checkpoint_path`), loaded."""
    from affectmotion.model.checkpoint import load_checkpoint

    path = checkpoint_path(model)
    return path, load_checkpoint(path)
