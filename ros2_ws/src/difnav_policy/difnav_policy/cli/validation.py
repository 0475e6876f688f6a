"""`python -m difnav_policy.cli.validation --checkpoint C --bags DIR...`: the grounding table
(training.validation.grounding_table) of a checkpoint on held-out bags."""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from ..checkpoint import CheckpointError, load_checkpoint
from ..data.features import PackedSamples
from ..data.training_data import load_training_data
from ..training.validation import grounding_table


def main(argv=None) -> int:
    """`python -m difnav_policy.cli.validation --checkpoint C --bags DIR...`: the grounding table."""
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.cli.validation", description=main.__doc__)
    parser.add_argument("--checkpoint", required=True, type=Path)
    parser.add_argument("--bags", nargs="+", required=True, help="held-out expert bag directories")
    parser.add_argument("--max-samples", type=int, default=4096)
    parser.add_argument("--num-threads", type=int, default=1)
    parser.add_argument("--scene-dirs", nargs="+", default=(),
                        help="the datasets the bags were recorded in, for a checkpoint that reads the scenes "
                             "(a landmark pointer, the stated-goal control)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.num_threads)
    try:
        policy, _ = load_checkpoint(args.checkpoint)
        data = load_training_data(policy, args.bags, scene_dirs=args.scene_dirs)
    except (CheckpointError, OSError, ValueError) as error:
        parser.exit(2, f"validation: error: {error}\n")
    print(grounding_table(policy, PackedSamples(data.dataset), args.max_samples))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
