"""`ros2 run difnav_policy evaluate`: a checkpoint over an episode split, through the real ROS graph.

The simulator and the navigator run as separate processes; this process starts each episode,
sends its instruction and collects the simulator's EpisodeResult. `--agent oracle|random|forward`
evaluates a bound instead (the `baseline` node in the navigator's place, no checkpoint). Writes episodes.json/.csv,
summary.json/.md (TL, NE, OSR, SR, SPL, nDTW, SDTW, collisions per scene category) and top-down
PNGs of trajectories with the reference path and the diffusion samples of every decision.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from difnav_policy.baselines.bounds import KINDS as BOUNDS
from difnav_policy.episodes import select_episodes
from difnav_policy.evaluation import report
from difnav_policy.graph.params import (LOW_LEVEL_MAX_STEPS, checkpoint_observation,
                                        observation_fields, simulator_params)
from difnav_policy.graph.runner import run_episodes
from difnav_policy.graph.stack import Stack
from difnav_sim.observation import ObservationSpec


AGENTS = ("difnav", *BOUNDS)
BOUND_VIEW_SIZE = 64  # the bounds ignore the images: small views only make episodes faster


def bound_observation(width: int | None = None, height: int | None = None) -> dict:
    """The observation a bound is evaluated with: 12 views of width x height (default 64 x 64)."""
    width = BOUND_VIEW_SIZE if width is None else width
    height = BOUND_VIEW_SIZE if height is None else height
    if width < 1 or height < 1:
        raise ValueError(f"view size must be positive, got {width}x{height}")
    return {**observation_fields(ObservationSpec(height=height, width=width)),
            "oracle_radius": 0.5, "max_steps": 0}


def agent_observation(agent: str, checkpoint: Path | None, width: int | None = None,
                      height: int | None = None) -> dict:
    if agent not in AGENTS:
        raise ValueError(f"unknown agent '{agent}'; expected one of {', '.join(AGENTS)}")
    if agent != "difnav":
        return bound_observation(width, height)
    if checkpoint is None:
        raise ValueError("agent 'difnav' needs a checkpoint")
    observation = checkpoint_observation(checkpoint)
    for name, value in (("width", width), ("height", height)):
        if value is not None and value != observation[name]:
            raise ValueError(f"{checkpoint} expects views of {name} {observation[name]}, got {value}")
    return observation


def evaluate(checkpoint: Path, dataset: Path, split: str, out_dir: Path, per_category=None,
             limit=None, episode_ids=None, plots: int = 6, seed: int = 0, num_samples: int = 0,
             max_steps: int = 0, timeout: float = 600.0, navigator_params=None,
             agent: str = "difnav", width: int | None = None, height: int | None = None) -> dict:
    """agent: "difnav" (the navigator with checkpoint) or a bound ("oracle", "random", "forward":
    the baseline node, checkpoint unused, views width x height, default 64 x 64).
    navigator_params go to the agent's node."""
    observation = agent_observation(agent, checkpoint, width, height)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r2r, episodes = select_episodes(dataset, split, per_category, limit, episode_ids)
    began = time.monotonic()
    with Stack(out_dir / "logs") as stack:
        stack.start("simulator", "difnav_sim", "simulator",
                    params=simulator_params(dataset, split, observation, seed, max_steps))
        if agent == "difnav":
            stack.start("navigator", "difnav_policy", "navigator",
                        params={"checkpoint": str(checkpoint), "num_samples": num_samples,
                                "seed": seed, **(navigator_params or {})})
        else:
            stack.start("baseline", "difnav_policy", "baseline",
                        params={"kind": agent, "seed": seed,
                                "waypoint_spacing": float(observation["oracle_radius"]),
                                **(navigator_params or {})})
        runs, failures = run_episodes(stack, episodes, split, timeout,
                                      f"evaluate {agent} {split}")
    wall = time.monotonic() - began
    rows = report.episode_rows(runs)
    summary = report.summarise(rows)
    report.write_results(out_dir, rows, summary, {
        "agent": agent, "checkpoint": str(checkpoint) if agent == "difnav" else None,
        "dataset": str(dataset), "split": split, "observation": observation,
        "failures": failures, "wall_time_s": wall,
        "episodes_per_hour": 3600.0 * len(runs) / wall if wall > 0 else 0.0})
    plot_runs(runs[:plots], r2r, out_dir)
    return summary


def plot_runs(runs, r2r, out_dir: Path) -> None:
    from difnav_sim.scenes.scene import load_scene

    scenes = {}
    for run in runs:
        episode = r2r.get(run.episode_id)
        path = r2r.scene_path(episode)
        if path not in scenes:
            scenes[path] = load_scene(path)
        report.plot_run(run, scenes[path], out_dir / f"episode_{run.episode_id}.png")


def parse_args(argv):
    from difnav_policy.resources import default_checkpoint_path

    parser = argparse.ArgumentParser(prog="ros2 run difnav_policy evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", choices=AGENTS, default="difnav",
                        help="difnav: the navigator with --checkpoint; oracle, random, forward: "
                             "the bounds (the baseline node, no checkpoint)")
    parser.add_argument("--checkpoint", type=Path, default=default_checkpoint_path())
    parser.add_argument("--width", type=int, default=None,
                        help="view width [px]: the checkpoint's for difnav, 64 for the bounds")
    parser.add_argument("--height", type=int, default=None,
                        help="view height [px]: the checkpoint's for difnav, 64 for the bounds")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="dataset directory or split file (default: the procedural default)")
    parser.add_argument("--split", default="val_seen")
    parser.add_argument("--per-category", type=int, default=None,
                        help="N episodes of each scene category, route-balanced (one instruction per route first)")
    parser.add_argument("--episodes", type=int, default=None, help="at most N episodes, route-balanced")
    parser.add_argument("--episode-ids", nargs="*", default=None)
    parser.add_argument("--out", type=Path, default=Path("out/evaluate"))
    parser.add_argument("--plots", type=int, default=6, help="top-down PNGs of the first N episodes")
    parser.add_argument("--num-samples", type=int, default=0,
                        help="diffusion samples per decision (default 0: the checkpoint's num_samples)")
    parser.add_argument("--max-steps", type=int, default=0,
                        help="decisions per episode before it ends (0: the simulator's, DifNav's 75; "
                             f"{LOW_LEVEL_MAX_STEPS} for a discrete-action checkpoint)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per episode")
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.agent == "difnav" and not args.checkpoint.exists():
        print(f"evaluate: checkpoint {args.checkpoint} does not exist", file=sys.stderr)
        return 2
    try:
        agent_observation(args.agent, args.checkpoint, args.width, args.height)
    except ValueError as error:
        print(f"evaluate: {error}", file=sys.stderr)
        return 2
    dataset = args.dataset
    if dataset is None:
        from difnav_sim.tasks.dataset import ensure_default_dataset
        dataset = Path(ensure_default_dataset())
    summary = evaluate(args.checkpoint, dataset, args.split, args.out, args.per_category,
                       args.episodes, args.episode_ids, args.plots, args.seed, args.num_samples,
                       args.max_steps, args.timeout, agent=args.agent, width=args.width,
                       height=args.height)
    print(report.markdown_table(summary))
    print(f"results in {args.out}/ (episodes.csv, summary.md, episode_*.png)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
