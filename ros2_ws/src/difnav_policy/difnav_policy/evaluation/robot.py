"""`evaluate --robot RIG`: a checkpoint driven as on a robot, each node its own process.

The simulator in robot mode (cmd_vel integrated with the lock-step collision model, odometry at
50 Hz, the rig's cameras at 10 Hz, all in simulated time on /clock) + panorama_assembler (the
rig's images -> the checkpoint's panorama) + the navigator in asynchronous mode
(navigator_robot.yaml: decide, wait for arrival, decide on the next panorama) + waypoint_follower
(/waypoint_goal -> cmd_vel). Every node but the simulator runs on use_sim_time, so the results
do not depend on the machine's load. Episodes are started and scored as in the lock-step
evaluation (graph.runner), so episodes.csv has the same columns.

Rigs (RIGS): four_cameras (four 90-degree 160x120 RGB-D cameras at 0/90/180/270 degrees),
equirect (one 360 RGB-D camera, 256x128) and rotate (one forward camera: the robot turns in
place through the panorama's headings before each decision, panorama_assembler mode rotate).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from difnav_policy.graph.stack import config_file, params_file_args

DEFAULT_MAX_STEPS = 75  # the simulator's, DifNav's decision budget per episode
ROBOT_NODES = ("simulator", "panorama_assembler", "navigator", "waypoint_follower")


@dataclass(frozen=True)
class RobotRig:
    """simulator_rig: the simulator's `rig` parameter; assembler_params: the assembler's params
    file in difnav_policy's config/; assembler_mode: its `mode` parameter; seconds_per_step: the
    simulated time an episode may take per decision (the simulator's max_episode_time is
    max_steps times it): driving 0.5 m and turning, plus a turn in place for rotate."""

    simulator_rig: str
    assembler_params: str
    assembler_mode: str
    seconds_per_step: float = 4.0


RIGS = {
    "four_cameras": RobotRig("cameras", "panorama_four_cameras.yaml", "cameras"),
    "equirect": RobotRig("equirect", "panorama_equirect.yaml", "equirect"),
    "rotate": RobotRig("rotate", "panorama_rotate.yaml", "rotate", seconds_per_step=12.0),
}


# A robot episode's wall-clock allowance against its simulated-time budget: simulated time runs
# at most real time, and slower on a loaded machine (a third of real time still ends in time).
WALL_PER_SIMULATED_SECOND = 3.0


def episode_steps(observation: dict, max_steps: int) -> int:
    """Decisions per robot episode: max_steps, else the checkpoint's, else DifNav's 75."""
    return max_steps or observation.get("max_steps", 0) or DEFAULT_MAX_STEPS


def episode_timeout(rig: str, observation: dict, max_steps: int, timeout: float) -> float:
    """The wall seconds an `evaluate --robot RIG` episode may take: at least timeout, and enough
    for the simulator's max_episode_time (steps x the rig's seconds_per_step) at a third of real
    time; a rotate episode of 75 decisions has 900 s of simulated time."""
    budget = episode_steps(observation, max_steps) * RIGS[rig].seconds_per_step
    return max(timeout, WALL_PER_SIMULATED_SECOND * budget)


def start_robot_stack(stack, rig: str, dataset: Path, split: str, observation: dict, seed: int,
                      max_steps: int, checkpoint: Path, num_samples: int,
                      node_params: dict | None = None) -> None:
    """The four processes of `evaluate --robot RIG` on stack (a graph.stack.Stack); node_params:
    {node name (ROBOT_NODES): {parameter: value}}, applied after the rig's."""
    if rig not in RIGS:
        raise ValueError(f"unknown robot rig {rig!r}; expected one of {', '.join(RIGS)}")
    spec = RIGS[rig]
    sim_time = {"use_sim_time": True}
    extra = {name: (node_params or {}).get(name, {}) for name in ROBOT_NODES}
    steps = episode_steps(observation, max_steps)
    stack.start("simulator", "difnav_sim", "simulator",
                extra_args=params_file_args(config_file("difnav_sim", "simulator_robot.yaml")),
                params={"mode": "robot", "rig": spec.simulator_rig, "dataset": str(dataset),
                        "split": split, "auto_start": False, "seed": seed,
                        "max_depth": observation["max_depth"],
                        "max_steps": steps, "max_episode_time": steps * spec.seconds_per_step,
                        **extra["simulator"]})
    stack.start("panorama_assembler", "difnav_policy", "panorama_assembler",
                extra_args=params_file_args(config_file("difnav_policy", spec.assembler_params)),
                params={**sim_time, "mode": spec.assembler_mode,
                        "num_views": observation["num_views"], "width": observation["width"],
                        "height": observation["height"], "max_depth": observation["max_depth"],
                        **extra["panorama_assembler"]})
    stack.start("navigator", "difnav_policy", "navigator",
                extra_args=params_file_args(config_file("difnav_policy", "navigator_robot.yaml")),
                params={**sim_time, "checkpoint": str(checkpoint), "num_samples": num_samples,
                        "seed": seed, **extra["navigator"]})
    stack.start("waypoint_follower", "difnav_policy", "waypoint_follower",
                extra_args=params_file_args(config_file("difnav_policy", "waypoint_follower.yaml")),
                params={**sim_time, **({"publish_zero_when_idle": False} if rig == "rotate" else {}),
                        **extra["waypoint_follower"]})
