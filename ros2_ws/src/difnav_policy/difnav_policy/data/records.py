"""In-memory form of one recorded episode: what an episode bag holds, decoded to numpy."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from difnav_common.observation import DEFAULT_SPEC


@dataclass
class DecisionRecord:
    """One DAgger decision and the panorama the policy saw when it took it (odom frame, metres)."""

    step: int
    rgb: np.ndarray | None  # [V, H, W, 3] uint8; None when read without images
    depth: np.ndarray | None  # [V, H, W] float32, metres along each view axis
    headings: np.ndarray  # [V] float32, view headings relative to base_link +x [rad]
    pose: tuple[float, float, float, float]  # agent (x, y, z, yaw) at the decision
    label_valid: bool
    expert_waypoint: np.ndarray  # [3]
    expert_stop: bool
    expert_geodesic_distance: float
    expert_executed: bool
    executed_waypoint: np.ndarray  # [3]
    executed_stop: bool
    policy_waypoint: np.ndarray  # [3]
    policy_stop: bool
    policy_predicted_distance: float
    hfov: float = DEFAULT_SPEC.hfov
    max_depth: float = DEFAULT_SPEC.max_depth
    stamp_ns: int = 0  # log time of the decision in the bag
    panorama_stamp_ns: int = 0  # log time of the panorama paired with it


@dataclass
class EpisodeRecord:
    """An episode as recorded: the /episode info, the instruction, the decisions and the result."""

    episode_id: str
    scene_id: str = ""
    trajectory_id: str = ""
    scene_category: str = ""
    split: str = ""
    instruction: str = ""
    start_pose: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    goal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    success_radius: float = 3.0
    geodesic_distance: float = 0.0
    reference_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    max_steps: int = 0
    decisions: list[DecisionRecord] = field(default_factory=list)
    result: dict | None = None  # EpisodeResult fields, None when the episode did not end in the bag
    complete: bool = False  # the writer closed the bag and marked it complete
    unpaired_decisions: int = 0  # decisions dropped because no panorama preceded them
    path: Path | None = None
    # Per-decision policy inputs attached after reading, key -> [decisions, D] floats: the samples'
    # batches carry each under its key (data.training_data's prepare_records attaches them; the
    # bags do not hold them).
    inputs: dict[str, np.ndarray] = field(default_factory=dict)
