"""``affectmotion vet-seeds``: keep the seed windows a trained model walks on from.

    affectmotion vet-seeds --model M --data DIR --out VETTED.npz [--seconds 10]
                           [--seed-balance LABEL]

Every seed window of the checkpoint is run for a few seconds at each probe state its zone
seeds (:mod:`affectmotion.training.seeds`); the windows whose streams stop walking, freeze or
leave the training range are dropped, and the result is written to ``--out`` with the weights
unchanged. ``affectmotion train`` does the same at the end of every run; this command is for
checkpoints written before it did, and to see which windows a model stops from. With
``--seed-balance LABEL`` the candidate windows are first chosen again from the training clips,
shared equally among the values of that clip label (``[data] seed_balance``, e.g. ``dataset``).
The work is :func:`affectmotion.training.vet_again`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from affectmotion.cli import common
from affectmotion.cli.argtypes import non_negative_float
from affectmotion.errors import ConfigError
from affectmotion.training.config import DataConfig


def cmd_vet_seeds(args: argparse.Namespace) -> int:
    from affectmotion.model.checkpoint import save_checkpoint
    from affectmotion.training import vet_again

    path, ckpt = common.load_model(args.model)
    out = Path(args.out)
    if out.resolve() == path.resolve():
        raise ConfigError(f"--out {out} is the model itself: write the vetted copy elsewhere")
    vetted, vetting = vet_again(
        ckpt,
        data_root=args.data,
        seconds=args.seconds,
        seed_balance=args.seed_balance,
        where=str(path),
        progress=not args.quiet,
        **common.options(args, "allow_outside", "allow_duplicates"),
    )
    for line in vetting.lines():
        print(line)
    save_checkpoint(out, vetted)
    print(f"wrote {out}")
    return 0


DESCRIPTION = (
    "Run every seed window of a checkpoint for a few seconds at each state its zone seeds (the "
    "zone centres and the grid at -1.5, 0, +1.5) and write a copy that keeps only the windows "
    "whose streams stay bounded, walking and moving."
)


def register(subparsers: common.Subparsers) -> None:
    help_ = "drop the seed windows a trained model stops walking from"
    p = common.add_command(
        subparsers, "vet-seeds", cmd_vet_seeds, help=help_, description=DESCRIPTION
    )
    common.add_model_option(p, required=True)
    common.add_data_option(p, "data root of its training corpus")
    common.add_manifest_options(p)
    common.add_out_option(p, "where to write the vetted checkpoint")
    common.add_quiet_option(p)
    p.add_argument(
        "--seconds",
        type=non_negative_float,
        default=DataConfig.vet_seconds,
        help="how long each window is run at each probe state "
        f"(default {DataConfig.vet_seconds:g})",
    )
    p.add_argument(
        "--seed-balance",
        metavar="LABEL",
        default=None,
        help=(
            "choose the candidate windows again from the training clips, shared equally among "
            "the values of this clip label (e.g. dataset); '' for no balance"
        ),
    )
