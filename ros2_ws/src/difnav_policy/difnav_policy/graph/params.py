"""Parameters of the graph's processes: the observation the simulator renders for a policy (from
its checkpoint or its config) and the simulator's own parameters."""

from __future__ import annotations

from pathlib import Path

from difnav_common.observation import ObservationSpec

# Decisions per episode of the discrete baseline (0.25 m / 15 degree actions) when --max-steps
# is 0: four times DifNav's 75, so its path budget (up to 75 m straight ahead) exceeds DifNav's
# 37.5 m; VLN-CE's 500 would only lengthen failures.
LOW_LEVEL_MAX_STEPS = 300


def observation_fields(spec: ObservationSpec) -> dict:
    """The spec's part of an observation dict (what simulator_params passes on; the simulator's
    field of view stays its default, the spec's)."""
    return {"num_views": spec.num_views, "height": spec.height, "width": spec.width,
            "max_depth": spec.max_depth}


def checkpoint_observation(checkpoint: Path) -> dict:
    """The observation a checkpoint expects (views, resolution, depth range), read from its config."""
    from difnav_policy.checkpoint import observation_spec, read_checkpoint_config

    config = read_checkpoint_config(checkpoint)
    return {**observation_fields(observation_spec(config)),
            "oracle_radius": config.waypoint_spacing,
            "max_steps": LOW_LEVEL_MAX_STEPS if config.action_head == "discrete" else 0}


def config_observation(config) -> dict:
    """The observation a policy config expects, for recording demonstrations before training."""
    return {"num_views": config.num_views, "height": config.rgb_hw[0], "width": config.rgb_hw[1],
            "max_depth": config.max_depth, "oracle_radius": config.waypoint_spacing}


def simulator_params(dataset: Path, split: str, observation: dict, seed: int,
                     max_steps: int) -> dict:
    return {"dataset": str(dataset), "split": split, "auto_start": False,
            "width": observation["width"], "height": observation["height"],
            "num_views": observation["num_views"], "max_depth": observation["max_depth"],
            "seed": seed, "max_steps": max_steps or observation.get("max_steps", 0)}
