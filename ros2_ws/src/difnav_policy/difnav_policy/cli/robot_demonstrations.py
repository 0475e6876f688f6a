"""`python -m difnav_policy.cli.robot_demonstrations`: robot bags (standard topics only) of the
geodesic expert driving the robot-mode simulator through waypoint_follower
(graph.robot_demonstrations), one per episode, for `train --bags`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..episodes import select_episodes
from ..graph.robot_demonstrations import record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.cli.robot_demonstrations",
                                     description=__doc__)
    parser.add_argument("--dataset", type=Path, default=None,
                        help="dataset directory (default: the procedural default)")
    parser.add_argument("--split", default="train")
    parser.add_argument("--episodes", type=int, default=None, help="at most N episodes, route-balanced")
    parser.add_argument("--per-category", type=int, default=None, help="N episodes per scene category")
    parser.add_argument("--episode-ids", nargs="*", default=None)
    parser.add_argument("--out", type=Path, required=True, help="one bag per episode in here")
    parser.add_argument("--frame-rate", type=float, default=2.0,
                        help="camera frames kept per second of simulated time (the simulator's 10 Hz at most)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if not 0 < args.frame_rate <= 10:
        parser.error(f"--frame-rate must be in (0, 10], got {args.frame_rate}")
    dataset = args.dataset
    if dataset is None:
        from difnav_sim.tasks.dataset import ensure_default_dataset
        dataset = Path(ensure_default_dataset())
    _, episodes = select_episodes(dataset, args.split, args.per_category, args.episodes, args.episode_ids)
    stats = record(dataset, args.split, [e.episode_id for e in episodes], args.out,
                   frame_rate=args.frame_rate, seed=args.seed)
    print(f"{stats.episodes} robot bags in {args.out} ({stats.waypoints} waypoints, "
          f"{stats.failures} failed episodes, {stats.wall_s:.0f} s)")
    return 0 if stats.failures == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
