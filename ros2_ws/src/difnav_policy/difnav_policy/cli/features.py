"""`python -m difnav_policy.cli.features --config C BAG_DIR...`: fill the frozen-feature cache
(data.features.precompute) of episode bags before a training."""

from __future__ import annotations

import argparse
from typing import Sequence

import torch

from ..data.features import precompute
from ..model.config import load_config
from ..model.policy import DifNavPolicy


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m difnav_policy.cli.features --config C BAG_DIR...`: precompute frozen features."""
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.cli.features", description=main.__doc__)
    parser.add_argument("bags", nargs="+", help="bag directories (searched recursively)")
    parser.add_argument("--config", default="cpu", help="cpu | paper | path.json: the encoder settings")
    parser.add_argument("--cache-dir", default=None, help="default $DIFNAV_FEATURE_CACHE, else ~/.cache/difnav/features")
    parser.add_argument("--num-threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.num_threads)
    try:
        policy = DifNavPolicy(load_config(args.config))
    except ValueError as error:
        parser.exit(2, f"features: error: {error}\n")
    policy.optimize_for_inference()  # the traced EfficientNet: same features, faster
    before, computed = precompute(policy, args.bags, args.cache_dir, progress=not args.no_progress)
    print(f"{before} bags were cached, {computed} computed now")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
