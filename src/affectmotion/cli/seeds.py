"""``affectmotion vet-seeds``: keep the seed windows a trained model walks on from.

    affectmotion vet-seeds --model M --data DIR --out VETTED.npz [--seconds 10]
                           [--seed-balance LABEL]

Every seed window of the checkpoint is run for a few seconds at each probe state its zone
seeds (:mod:`affectmotion.training.vetting`); the windows whose streams stop walking, freeze or
leave the training range are dropped, and the result is written to ``--out`` with the weights
unchanged. ``affectmotion train`` does the same at the end of every run; this command is for
checkpoints written before it did, and to see which windows a model stops from. With
``--seed-balance LABEL`` the candidate windows are first chosen again from the training clips,
shared equally among the values of that clip label (``[data] seed_balance``, e.g. ``dataset``).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from affectmotion.cli.argtypes import non_negative_float
from affectmotion.errors import ConfigError


def cmd_vet_seeds(args: argparse.Namespace) -> int:
    from affectmotion.cli.train import training_data_of
    from affectmotion.corpus import load_corpus
    from affectmotion.model.checkpoint import load_checkpoint, save_checkpoint
    from affectmotion.pretrained import resolve_model
    from affectmotion.training.dataset import seed_candidates
    from affectmotion.training.vetting import with_vetted_seeds

    path = resolve_model(args.model)
    out = Path(args.out)
    if out.resolve() == path.resolve():
        raise ConfigError(f"--out {out} is the model itself: write the vetted copy elsewhere")
    ckpt = load_checkpoint(path)
    corpus = ckpt.meta.get("corpus")
    if not corpus or not ckpt.meta.get("train_clips"):
        raise ConfigError(f"{path}: the checkpoint does not name its training corpus and clips")
    candidates = None
    if args.seed_balance is None:
        clips = load_corpus(corpus, args.data, fps=float(ckpt.representation.fps_))
    else:  # the training clips again (copies included), to choose the candidates from
        options = {**ckpt.config.get("data", {}), "seed_balance": args.seed_balance}
        ckpt = dataclasses.replace(ckpt, config={**ckpt.config, "data": options})
        clips, prep = training_data_of(ckpt, corpus, args.data, options, str(path))
        candidates = seed_candidates(prep.train, clips, options)
    try:
        vetted, vetting = with_vetted_seeds(ckpt, clips, candidates, seconds=args.seconds)
    except ValueError as exc:
        raise ConfigError(f"{path}: corpus {corpus!r} under {args.data}: {exc}") from exc
    for line in vetting.lines():
        print(line)
    save_checkpoint(out, vetted)
    print(f"wrote {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "vet-seeds",
        help="drop the seed windows a trained model stops walking from",
        description=(
            "Run every seed window of a checkpoint for a few seconds at each state its zone "
            "seeds (the zone centres and the grid at -1.5, 0, +1.5) and write a copy that keeps "
            "only the windows whose streams stay bounded, walking and moving."
        ),
    )
    p.add_argument("--model", required=True, help="checkpoint file or pretrained model name")
    p.add_argument("--data", metavar="DIR", default=None, help="data root of its training corpus")
    p.add_argument("--out", required=True, help="where to write the vetted checkpoint")
    p.add_argument(
        "--seconds",
        type=non_negative_float,
        default=10.0,
        help="how long each window is run at each probe state (default 10)",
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
    p.set_defaults(func=cmd_vet_seeds)
