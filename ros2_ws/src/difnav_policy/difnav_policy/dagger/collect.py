"""DAgger collection through the ROS graph: the simulator, (navigator,) and dagger_expert as
separate processes, one episode bag per episode (graph.stack, graph.runner).

alpha 1 without a checkpoint records expert demonstrations; alpha < 1 rolls out a checkpoint,
the expert's action executed with probability alpha, the expert's label always recorded.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from difnav_policy.episodes import select_episodes
from difnav_policy.graph.params import checkpoint_observation, config_observation, simulator_params
from difnav_policy.graph.runner import run_episodes
from difnav_policy.graph.stack import Stack, wait_for
from difnav_policy.resources import default_checkpoint_path


def collect(dataset: Path, split: str, episode_ids, bag_dir: Path, alpha: float,
            checkpoint: Path | None, out_dir: Path, seed: int = 0, observation=None,
            storage: str = "mcap", max_steps: int = 0, timeout: float = 600.0):
    """Runs episodes with dagger_expert recording one bag each; returns the runs, the failures
    and the wall time [s]. observation: the simulator's (default: the checkpoint's, else the
    default policy config's)."""
    if checkpoint is None and alpha != 1.0:
        raise ValueError("without a checkpoint only expert demonstrations (alpha 1) can be recorded")
    if observation is None:
        from difnav_policy.model.config import load_config

        observation = checkpoint_observation(checkpoint) if checkpoint else \
            config_observation(load_config("cpu"))
    _, episodes = select_episodes(dataset, split, None, None, episode_ids)
    bag_dir.mkdir(parents=True, exist_ok=True)
    # A private ROS domain: nodes left over from another run cannot answer this collection.
    with Stack(out_dir / "logs", private_domain=True) as stack:
        print(f"dagger collect: the nodes run on the private ROS domain {stack.domain_id}", file=sys.stderr)
        sim_params = simulator_params(dataset, split, observation, seed, max_steps)

        def restart_simulator():
            stack.processes["simulator"].restart()

        stack.start("simulator", "difnav_sim", "simulator", params=sim_params)
        if checkpoint is not None:
            stack.start("navigator", "difnav_policy", "navigator",
                        # The expert may replace a stop by its waypoint: the episode goes on.
                        params={"checkpoint": str(checkpoint), "seed": seed,
                                "idle_after_stop": False},
                        remaps={"waypoint_goal": "policy/waypoint_goal", "stop": "policy/stop"})
        stack.start("dagger_expert", "difnav_policy", "dagger_expert",
                    params={"alpha": float(alpha), "bag_dir": str(bag_dir), "seed": seed,
                            "storage": storage, "expert_only": checkpoint is None,
                            "oracle_radius": float(observation["oracle_radius"])})
        began = time.monotonic()
        runs, failures = run_episodes(stack, episodes, split, timeout,
                                      f"collect alpha={alpha:g}", restart_simulator,
                                      navigator=checkpoint is not None)
        # The expert writes the last result and closes its bag just after the runner saw it.
        wait_for(lambda: not recording(bag_dir), 15.0)
        wall = time.monotonic() - began
    return runs, failures, wall


def collect_checkpoint(alpha: float, checkpoint: Path | None) -> Path | None:
    """The policy `dagger collect` rolls out: --checkpoint; none for expert demonstrations
    (alpha 1); else the bundled checkpoint, the navigator node's default, said on stderr.
    Raises ValueError when that is needed and this checkout has none."""
    if checkpoint is not None or alpha == 1.0:
        return checkpoint
    bundled = default_checkpoint_path()
    if not bundled.exists():
        raise ValueError(f"alpha {alpha:g} needs a policy: no --checkpoint given and no bundled "
                         f"checkpoint at {bundled}")
    print(f"dagger collect: no --checkpoint given: alpha {alpha:g} rolls out the bundled "
          f"checkpoint {bundled}", file=sys.stderr)
    return bundled


def recording(bag_dir: Path) -> bool:
    """A bag is still being written (dagger_expert works in <name>.partial/)."""
    return any(p.name.endswith(".partial") for p in bag_dir.iterdir())


def bag_size_mb(bag_dir: Path) -> float:
    files = [p for p in bag_dir.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files) / 1e6
