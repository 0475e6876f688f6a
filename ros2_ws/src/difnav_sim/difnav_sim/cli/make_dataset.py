"""`ros2 run difnav_sim make_dataset`: the command line of tasks.dataset (the procedural default
dataset, or one of the given sizes)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from ..scenes.procedural import CATEGORIES
from ..tasks import dataset
from ..tasks.dataset import (DEFAULT_CONFIG, RouteSamplingError, ensure_default_dataset, load_manifest, make_dataset,
                             manifest_summary)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="make_dataset", description=dataset.__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="dataset directory (default: the default dataset under $DIFNAV_DATA_DIR or ~/.cache/difnav)")
    parser.add_argument("--categories", nargs="+", default=list(CATEGORIES), choices=list(CATEGORIES))
    parser.add_argument("--scenes-per-category", type=int, default=DEFAULT_CONFIG["scenes_per_category"],
                        help="scenes for train and val_seen per category")
    parser.add_argument("--unseen-scenes-per-category", type=int, default=None,
                        help="new scenes for val_unseen per category (default: half, at least 1)")
    parser.add_argument("--episodes-per-scene", type=int, default=DEFAULT_CONFIG["episodes_per_scene"],
                        help="train routes per scene; each route gives --instructions-per-route episodes")
    parser.add_argument("--val-episodes-per-scene", type=int, default=None,
                        help="val_seen / val_unseen routes per scene (default: half of --episodes-per-scene)")
    parser.add_argument("--instructions-per-route", type=int, default=3)
    parser.add_argument("--extra-train-routes-per-scene", type=int, default=0,
                        help="more train routes in every seen scene; val_seen and val_unseen stay the same")
    parser.add_argument("--extra-train-scenes-per-category", type=int, default=0,
                        help="train-only scenes per category; val_seen and val_unseen stay the same")
    parser.add_argument("--goals-per-start", type=int, default=1,
                        help="extra train routes in groups sharing a start pose, each to another goal")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-distance", type=float, default=DEFAULT_CONFIG["min_distance"])
    parser.add_argument("--max-distance", type=float, default=DEFAULT_CONFIG["max_distance"])
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.out is None:
        out = ensure_default_dataset(progress=not args.no_progress)
        manifest = load_manifest(out)
    else:
        out = args.out
        try:
            manifest = make_dataset(
                out, args.categories, args.scenes_per_category, args.episodes_per_scene, args.seed,
                args.min_distance, args.max_distance, args.unseen_scenes_per_category,
                args.val_episodes_per_scene, args.instructions_per_route, progress=not args.no_progress,
                extra_train_routes_per_scene=args.extra_train_routes_per_scene,
                extra_train_scenes_per_category=args.extra_train_scenes_per_category,
                goals_per_start=args.goals_per_start)
        except (ValueError, RouteSamplingError) as error:
            parser.exit(2, f"make_dataset: error: {error}\n")
    print(f"dataset in {out}")
    print(manifest_summary(manifest))
    return 0


if __name__ == "__main__":
    sys.exit(main())
