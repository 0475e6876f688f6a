"""Pick a held-out part of a train split for choosing recipes and checkpoints (never val_seen):
whole start-pose groups of routes in the seen scenes, none of which the default dataset has.

    python scripts/holdout_routes.py data/big data/default --groups-per-category 3 --out runs/s6/holdout_ids.txt

Writes the held-out episode ids (every instruction of every picked route), one per line; training
must leave out their bags (`--exclude` of the same script moves them aside)."""

import argparse
import gzip
import json
import random
import shutil
from collections import defaultdict
from pathlib import Path


def episodes(dataset: Path) -> list[dict]:
    return json.load(gzip.open(dataset / "episodes" / "train" / "train.json.gz"))["episodes"]


def route_key(e: dict) -> tuple:
    return e["scene_id"], tuple(e["start_position"]), json.dumps(e["goals"], sort_keys=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("dataset", type=Path)
    p.add_argument("base", type=Path, help="a dataset whose train routes are never held out (the default one)")
    p.add_argument("--groups-per-category", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--exclude", nargs="*", type=Path, default=[],
                   help="bag directories: move the held-out episodes' bags to <dir>_holdout")
    args = p.parse_args()
    base = {route_key(e) for e in episodes(args.base)}
    seen = {e["scene_id"] for e in json.load(gzip.open(args.dataset / "episodes" / "val_seen" / "val_seen.json.gz"))["episodes"]}
    groups = defaultdict(list)
    for e in episodes(args.dataset):
        if e["scene_id"] in seen and route_key(e) not in base:
            groups[(e["scene_category"], e["scene_id"], tuple(e["start_position"]))].append(e)
    rng = random.Random(args.seed)
    picked = []
    for category in sorted({k[0] for k in groups}):
        keys = sorted(k for k in groups if k[0] == category)
        for key in rng.sample(keys, args.groups_per_category):
            picked += [str(e["episode_id"]) for e in groups[key]]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(picked) + "\n")
    print(f"{len(picked)} held-out episodes, {len(set(picked))} ids -> {args.out}")
    wanted = set(picked)
    for bag_dir in args.exclude:
        moved = 0
        target = bag_dir.with_name(bag_dir.name + "_holdout")
        for bag in sorted(bag_dir.glob("episode_*")):
            if bag.name.split("-")[0].removeprefix("episode_") in wanted:
                target.mkdir(exist_ok=True)
                shutil.move(str(bag), target / bag.name)
                moved += 1
        print(f"{bag_dir}: {moved} held-out bags moved to {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
