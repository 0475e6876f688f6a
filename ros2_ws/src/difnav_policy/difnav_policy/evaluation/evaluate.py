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
from collections import defaultdict
from pathlib import Path

from tqdm import tqdm

from difnav_policy.baselines.bounds import KINDS as BOUNDS
from difnav_policy.evaluation import report
from difnav_policy.evaluation.runner import EpisodeRunner
from difnav_policy.evaluation.stack import Stack
from difnav_sim.observation import ObservationSpec


def dataset_split_file(dataset: Path, split: str) -> Path:
    if dataset.is_file():
        return dataset
    path = dataset / "episodes" / split / f"{split}.json.gz"
    if not path.exists():
        raise FileNotFoundError(f"no split '{split}' in dataset {dataset} (looked for {path})")
    return path


def route_balanced(episodes) -> list:
    """Episodes reordered so that every route (trajectory) comes once before any comes twice,
    categories interleaved: the first N then cover as many routes as N can."""
    by_category: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for episode in episodes:
        route = str(episode.trajectory_id) if episode.trajectory_id not in (None, "") else str(episode.episode_id)
        by_category[episode.scene_category or "user"][route].append(episode)
    per_category = []
    for routes in by_category.values():
        rounds = max(len(members) for members in routes.values())
        per_category.append([members[k] for k in range(rounds) for members in routes.values()
                             if k < len(members)])
    longest = max((len(c) for c in per_category), default=0)
    return [c[i] for i in range(longest) for c in per_category if i < len(c)]


def select_episodes(dataset: Path, split: str, per_category: int | None, limit: int | None,
                    episode_ids=None):
    """The episodes to run: the given ids in order, else the whole split; --per-category N and
    --episodes N pick route-balanced subsets (one instruction per route before a second one)."""
    from difnav_sim.tasks.episode import load_r2r

    r2r = load_r2r(dataset_split_file(dataset, split))
    episodes = route_balanced(list(r2r))
    if episode_ids:
        wanted = [str(e) for e in episode_ids]
        missing = [e for e in wanted if e not in r2r]
        if missing:
            raise KeyError(f"episodes not in split '{split}': {missing}")
        episodes = [r2r.get(e) for e in wanted]
    elif per_category:
        by_category = defaultdict(list)
        for episode in episodes:
            by_category[episode.scene_category or "user"].append(episode)
        episodes = route_balanced([e for members in by_category.values() for e in members[:per_category]])
    if limit:
        episodes = episodes[:limit]
    return r2r, episodes


def checkpoint_observation(checkpoint: Path) -> dict:
    """The observation a checkpoint expects (views, resolution, depth range), read from its config."""
    from difnav_policy.checkpoint import observation_spec, read_checkpoint_config

    config = read_checkpoint_config(checkpoint)
    return {**observation_fields(observation_spec(config)),
            "oracle_radius": config.waypoint_spacing,
            "max_steps": LOW_LEVEL_MAX_STEPS if config.action_head == "discrete" else 0}


def observation_fields(spec: ObservationSpec) -> dict:
    """The spec's part of an observation dict (what simulator_params passes on; the simulator's
    field of view stays its default, the spec's)."""
    return {"num_views": spec.num_views, "height": spec.height, "width": spec.width,
            "max_depth": spec.max_depth}


# Decisions per episode of the discrete baseline (0.25 m / 15 degree actions) when --max-steps
# is 0: four times DifNav's 75, so its path budget (up to 75 m straight ahead) exceeds DifNav's
# 37.5 m; VLN-CE's 500 would only lengthen failures.
LOW_LEVEL_MAX_STEPS = 300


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


def simulator_params(dataset: Path, split: str, observation: dict, seed: int,
                     max_steps: int) -> dict:
    return {"dataset": str(dataset), "split": split, "auto_start": False,
            "width": observation["width"], "height": observation["height"],
            "num_views": observation["num_views"], "max_depth": observation["max_depth"],
            "seed": seed, "max_steps": max_steps or observation.get("max_steps", 0)}


def run_episodes(stack: Stack, episodes, split: str, timeout: float, progress: str,
                 restart_simulator=None, navigator: bool = True):
    """Runs each episode once through the graph; a dead simulator is restarted (and the episode
    retried once) when restart_simulator is given."""
    runner = EpisodeRunner(f"difnav_runner_{int(time.time() * 1000) % 100000}")
    runs, failures = [], []
    try:
        runner.wait_ready(timeout=180.0, liveness=stack.check, navigator=navigator)
        for episode in tqdm(episodes, desc=progress, unit="episode"):
            for attempt in range(2):
                try:
                    runs.append(runner.run(episode.episode_id, split, timeout=timeout,
                                           liveness=stack.check))
                    break
                except (RuntimeError, TimeoutError) as error:
                    if attempt == 0 and restart_simulator is not None:
                        tqdm.write(f"episode {episode.episode_id}: {error}; restarting the simulator")
                        restart_simulator()
                        runner.reconnect()
                        runner.wait_ready(timeout=180.0, liveness=stack.check,
                                          navigator=navigator)
                        continue
                    failures.append({"episode_id": episode.episode_id, "error": str(error)})
                    tqdm.write(f"episode {episode.episode_id} failed: {error}")
                    break
    finally:
        runner.close()
    return runs, failures


def evaluate(checkpoint: Path, dataset: Path, split: str, out_dir: Path, per_category=None,
             limit=None, episode_ids=None, plots: int = 6, seed: int = 0, num_samples: int = 8,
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
    parser.add_argument("--num-samples", type=int, default=8)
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
