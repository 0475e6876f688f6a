"""`ros2 run difnav_policy evaluate`: a checkpoint over an episode split, through the real ROS graph.

The simulator and the navigator run as separate processes; this process starts each episode,
sends its instruction and collects the simulator's EpisodeResult. `--agent oracle|random|forward`
evaluates a bound instead (the `baseline` node in the navigator's place, no checkpoint). Writes episodes.json/.csv,
summary.json/.md (TL, NE, OSR, SR, SPL, nDTW, SDTW, collisions per scene category) and top-down
PNGs of trajectories with the reference path and the diffusion samples of every decision.
"""

from __future__ import annotations

import time
from pathlib import Path

from difnav_policy.baselines.bounds import KINDS as BOUNDS
from difnav_policy.episodes import select_episodes
from difnav_policy.evaluation import report
from difnav_policy.evaluation.robot import ROBOT_NODES, episode_timeout, start_robot_stack
from difnav_policy.graph.params import checkpoint_observation, observation_fields, simulator_params
from difnav_policy.graph.runner import run_episodes
from difnav_policy.graph.stack import Stack
from difnav_common.observation import ObservationSpec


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
             max_steps: int = 0, timeout: float = 600.0, node_params=None,
             agent: str = "difnav", width: int | None = None, height: int | None = None,
             robot: str | None = None) -> dict:
    """agent: "difnav" (the navigator with checkpoint) or a bound ("oracle", "random", "forward":
    the baseline node, checkpoint unused, views width x height, default 64 x 64).
    node_params: {node name: {parameter: value}} applied last to that node (the lock-step
    stack's simulator and navigator or baseline; the robot stack's four nodes: stack_nodes()).
    robot: a rig of evaluation.robot.RIGS: the navigator driven as on a robot (robot-mode
    simulator, panorama_assembler, asynchronous navigator, waypoint_follower) instead of
    lock-step; its episodes get at least episode_timeout() wall seconds. timeout: wall seconds
    per episode; one past it is listed in the failures, not scored."""
    observation = agent_observation(agent, checkpoint, width, height)
    if robot is not None and agent != "difnav":
        raise ValueError("--robot evaluates the navigator (agent difnav) only")
    node_params = node_params or {}
    check_node_params(node_params, agent, robot)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r2r, episodes = select_episodes(dataset, split, per_category, limit, episode_ids)
    began = time.monotonic()
    if robot is not None:
        timeout = episode_timeout(robot, observation, max_steps, timeout)
    with Stack(out_dir / "logs") as stack:
        if robot is not None:
            start_robot_stack(stack, robot, dataset, split, observation, seed, max_steps,
                              checkpoint, num_samples, node_params)
        else:
            stack.start("simulator", "difnav_sim", "simulator",
                        params={**simulator_params(dataset, split, observation, seed, max_steps),
                                **node_params.get("simulator", {})})
            if agent == "difnav":
                stack.start("navigator", "difnav_policy", "navigator",
                            params={"checkpoint": str(checkpoint), "num_samples": num_samples,
                                    "seed": seed, **node_params.get("navigator", {})})
            else:
                stack.start("baseline", "difnav_policy", "baseline",
                            params={"kind": agent, "seed": seed,
                                    "waypoint_spacing": float(observation["oracle_radius"]),
                                    **node_params.get("baseline", {})})
        runs, failures = run_episodes(stack, episodes, split, timeout,
                                      f"evaluate {agent} {split}" + (f" robot {robot}" if robot else ""))
    wall = time.monotonic() - began
    rows = report.episode_rows(runs)
    summary = report.summarise(rows)
    report.write_results(out_dir, rows, summary, {
        "agent": agent, "robot": robot, "checkpoint": str(checkpoint) if agent == "difnav" else None,
        "dataset": str(dataset), "split": split, "observation": observation,
        "failures": failures, "wall_time_s": wall,
        "episodes_per_hour": 3600.0 * len(runs) / wall if wall > 0 else 0.0})
    plot_runs(runs[:plots], r2r, out_dir)
    return summary


def stack_nodes(agent: str = "difnav", robot: str | None = None) -> tuple[str, ...]:
    """The node names of an evaluation's stack (what node_params and `--param` may name)."""
    if robot is not None:
        return ROBOT_NODES
    return ("simulator", "navigator" if agent == "difnav" else "baseline")


def check_node_params(node_params: dict, agent: str = "difnav", robot: str | None = None) -> None:
    """ValueError when node_params names a node the evaluation does not run."""
    unknown = sorted(set(node_params) - set(stack_nodes(agent, robot)))
    if unknown:
        raise ValueError(f"no node {', '.join(unknown)} in this evaluation (its nodes: "
                         f"{', '.join(stack_nodes(agent, robot))})")


def plot_runs(runs, r2r, out_dir: Path) -> None:
    from difnav_sim.scenes.scene import load_scene

    scenes = {}
    for run in runs:
        episode = r2r.get(run.episode_id)
        path = r2r.scene_path(episode)
        if path not in scenes:
            scenes[path] = load_scene(path)
        report.plot_run(run, scenes[path], out_dir / f"episode_{run.episode_id}.png")
