"""`python -m difnav_policy.cli.validation --checkpoint C --bags DIR...`: the grounding table
(training.validation.grounding_table) of a checkpoint on held-out bags."""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from ..checkpoint import CheckpointError, load_checkpoint
from ..data.features import PackedSamples
from ..data.training_data import load_training_data
from ..model.policy import DifNavPolicy
from ..training.validation import grounding_table


def build_parser(prog: str = "python -m difnav_policy.cli.validation") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description="The grounding table of a checkpoint on "
                                     "held-out bags: waypoint errors with true and shuffled instructions.")
    parser.add_argument("--checkpoint", required=True, type=Path)
    parser.add_argument("--bags", nargs="+", required=True, help="held-out expert bag directories")
    parser.add_argument("--max-samples", type=int, default=4096)
    parser.add_argument("--num-threads", type=int, default=1)
    return parser


def run(args: argparse.Namespace, parser: argparse.ArgumentParser, policy_class: type = DifNavPolicy,
        prepare_records=None) -> int:
    """Print the table for parsed arguments; policy_class and prepare_records: as train()'s."""
    torch.set_num_threads(args.num_threads)
    try:
        policy, _ = load_checkpoint(args.checkpoint, policy_class=policy_class)
        data = load_training_data(policy, args.bags, prepare_records=prepare_records)
    except (CheckpointError, OSError, ValueError) as error:
        parser.exit(2, f"validation: error: {error}\n")
    print(grounding_table(policy, PackedSamples(data.dataset), args.max_samples))
    return 0


def main(argv=None) -> int:
    """`python -m difnav_policy.cli.validation --checkpoint C --bags DIR...`: the grounding table."""
    parser = build_parser()
    return run(parser.parse_args(argv), parser)


if __name__ == "__main__":
    raise SystemExit(main())
