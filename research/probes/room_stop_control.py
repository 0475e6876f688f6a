"""Privileged control for a stop that knows the room: the checkpoint's own stop, allowed to fire
only where the agent stands in the goal's room (the scene annotations' room under its pose),
and "inside the goal room for N decisions" alone, per kind of stop clause.

    python -m research.probes.room_stop_control --traces S0.json [S1.json ...] --dataset data/big [--split train]

The traces are stop_signals outputs on never-stop rollout bags (each decision names its bag);
the pose of every decision is read back from the bag. It also prints how far a room clause's goal
lies from its room's centre over the whole split. The landmark experiment
(research/recipes/recipe_landmark.sh, docs/experiments.md) used it to ask whether "stop in the
kitchen" fails for want of knowing where the kitchen is.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from difnav_policy.data.bags import read_episode_bag
from difnav_sim.tasks.episode import load_r2r, split_path
from research.landmarks.scenes import annotations_reader, episode_landmark_kinds


def in_goal_room(episodes: list[dict], dataset) -> None:
    """Adds "in_goal_room" to every decision (in place)."""
    annotations = annotations_reader(dataset)
    for e in episodes:
        if "bag" not in e:
            raise ValueError("the traces must come from stop_signals (each episode names its bag)")
        episode = dataset.get(e["episode_id"])
        scene = annotations(episode)
        if scene is None:
            raise ValueError(f"episode {episode.episode_id}: its scene has no annotations beside the mesh")
        room = scene.room_at(episode.goal_position)
        poses = {d.step: d.pose for d in read_episode_bag(e["bag"], images=False).decisions}
        for d in e["decisions"]:
            here = scene.room_at(poses[d["step"]][:3])
            d["in_goal_room"] = room is not None and here is not None and here.id == room.id


def room_goal_offsets(dataset, kinds) -> np.ndarray:
    """Planar distances [m] from each room clause's goal to the centroid of the room it lies in."""
    annotations, out = annotations_reader(dataset), []
    for episode in dataset.episodes:
        if kinds[episode.episode_id] != "room":
            continue
        scene = annotations(episode)
        room = scene.room_at(episode.goal_position) if scene is not None else None
        if room is not None:
            out.append(float(np.linalg.norm(np.asarray(room.centroid)[:2] - episode.goal_position[:2])))
    return np.asarray(out)


def first(decisions: list[dict], fires) -> int | None:
    return next((i for i, d in enumerate(decisions) if fires(i, d)), None)


def success_rates(runs, kinds, rule) -> dict[str, float]:
    table: dict[str, list[int]] = {}
    for run in runs:
        for e in run:
            i = rule(e["decisions"])
            distance = e["final_distance_m"] if i is None else e["decisions"][i]["distance_to_goal_m"]
            for key in ("all", kinds[str(e["episode_id"])]):
                hits = table.setdefault(key, [0, 0])
                hits[0] += distance <= e["success_radius_m"]
                hits[1] += 1
    return {k: 100.0 * a / b for k, (a, b) in sorted(table.items())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--traces", nargs="+", type=Path, required=True)
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--split", default="train")
    args = parser.parse_args(argv)
    dataset = load_r2r(split_path(args.dataset, args.split))
    kinds = episode_landmark_kinds(dataset)
    runs = [json.loads(p.read_text())["episodes"] for p in args.traces]
    for run in runs:
        in_goal_room(run, dataset)
    rules = {"own stop": lambda ds: first(ds, lambda i, d: d["policy_stop"]),
             "own stop, only inside the goal room": lambda ds: first(ds, lambda i, d: d["policy_stop"] and d["in_goal_room"])}
    for n in (1, 3, 6):
        rules[f"inside the goal room for {n} decisions"] = (
            lambda ds, n=n: first(ds, lambda i, d: i + 1 >= n and all(x["in_goal_room"] for x in ds[i + 1 - n:i + 1])))
    for name, rule in rules.items():
        print(f"{name}: " + ", ".join(f"{k} {v:.1f}" for k, v in success_rates(runs, kinds, rule).items()))
    offsets = room_goal_offsets(dataset, kinds)
    print(f"room clauses of the whole split: the goal lies {np.median(offsets):.1f} m from its room's centre "
          f"(10 % / 90 %: {np.percentile(offsets, 10):.1f} / {np.percentile(offsets, 90):.1f} m; "
          f"{len(offsets)} episodes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
