"""ResearchConfig: DifNavConfig plus the experiment-only levers and the diagnosis controls.

None of these is used by a bundled checkpoint, and the product (difnav_policy) has no branch for
any of them: research.extension.model implements them in subclasses of the product's modules. A
checkpoint that uses one is refused by the product's loader (difnav_policy.legacy_config) and
loads here (research.extension.load_research_checkpoint). Every field below was a DifNavConfig
field with the same name and default, so checkpoints written before the split load unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from difnav_policy.model.config import STOP_MODES, DifNavConfig

RESEARCH_STOP_MODES = STOP_MODES + ("within_radius",)
GOAL_HEAD_KINDS = ("mlp", "view_pointer", "landmark_pointer")
PRIVILEGED_GOAL_POINTS = ("goal", "stated", "landmark_in_sight")
STOP_SIGNALS = ("distance_head", "goal_head")


@dataclass
class ResearchConfig(DifNavConfig):
    """DifNavConfig's fields, and (Args):

    Experiment levers (not in the paper):
        stop_mode "within_radius" (a value of the product's field): BCE on "the goal is closer
            than stop_radius_m", the event the stop decides, so the head's capacity goes to the
            boundary instead of to far distances that never stop; stop when p > stop_probability.
        stop_radius_m: Label radius [m] of "within_radius": positive when the geodesic distance
            to the goal is below it. 2.0 leaves a metre of margin inside the 3 m success radius.
        detach_history_panoramas: Training speed: encode the past panoramas (depth CNN and
            panorama transformer) without gradient, so their trajectory tokens are constants of
            the backward pass and only the current panorama trains the panorama encoders. About
            1.25x more training samples/s at the bundled sizes on CPU; the cost: the encoders
            never learn what makes a past view useful as history. Acting runs exactly as without.
        goal_head_kind: "mlp" (default, the product's goal head), "view_pointer": the goal head
            chooses the view the goal lies in, each current view token attending to the
            instruction, and reads the offset and distance from that view (goal_pointers.py).
            "landmark_pointer": the same pointer aimed at the thing the instruction's last clause
            names, or "not in sight"; trained on the batch key "landmark" (the dataset's scenes
            give it: --scene-dirs), and its distance is the landmark's.
        goal_head_view_features: Pointer heads only: each view's query also reads that view's
            frozen RGB features through the head's own projection. Default False.
        stop_signal: What decides the stop. "distance_head" (default, the paper's): the distance
            head's score against its threshold. "goal_head": the goal head's straight-line
            distance [m] below goal_stop_m (needs goal_auxiliary_weight > 0); the distance head
            then only reports.
        goal_stop_m: Stop radius [m] of stop_signal "goal_head".
        stop_consecutive: The stop fires only after its signal has been below the threshold at
            this many decisions in a row (1: at the first; the agent counts, episode_stop.py).
        goal_stop_fallback: With stop_signal "goal_head" and a landmark goal head: the distance
            head's own stop also ends the episode while the goal head has not yet placed the
            landmark within goal_seen_m. Default False.
        goal_seen_m: The goal head's distance [m] below which the landmark counts as found, for
            goal_stop_fallback. Default 9.0 (the head reports 10 m for "not in sight").

    Diagnosis controls (inputs a robot does not have; only in-process evaluation gives them):
        privileged_goal: add the goal vector in the agent frame (forward, left, distance; each
            / 10 m) to the current trajectory token: a point-goal policy that separates control
            from language grounding.
        privileged_goal_point: Which point privileged_goal gives. "goal": the episode's goal (the
            point-goal control). "stated": the point the instruction's stop clause names
            (research.landmarks.scenes.stated_goal): the words grounded perfectly in the map.
            "landmark_in_sight": the named object or doorway (forward, left, distance to it, 1)
            only while it is in the camera's line of sight, else zeros: a perfect detector of the
            named thing. Both need the dataset folders for training (--scene-dirs).
    """

    detach_history_panoramas: bool = False
    stop_radius_m: float = 2.0
    goal_head_kind: str = "mlp"
    goal_head_view_features: bool = False
    stop_signal: str = "distance_head"
    goal_stop_m: float = 2.0
    stop_consecutive: int = 1
    goal_stop_fallback: bool = False
    goal_seen_m: float = 9.0
    privileged_goal: bool = False
    privileged_goal_point: str = "goal"

    @classmethod
    def choices(cls) -> dict[str, tuple[str, ...]]:
        return {**super().choices(), "stop_mode": RESEARCH_STOP_MODES, "goal_head_kind": GOAL_HEAD_KINDS,
                "stop_signal": STOP_SIGNALS, "privileged_goal_point": PRIVILEGED_GOAL_POINTS}

    def validate(self) -> None:
        super().validate()
        if self.privileged_goal_point != "goal" and not self.privileged_goal:
            raise ValueError(f"privileged_goal_point {self.privileged_goal_point!r} chooses the point of "
                             "privileged_goal: set privileged_goal too")
        if not (self.stop_radius_m > 0 and math.isfinite(self.stop_radius_m)):
            raise ValueError(f"stop_radius_m must be a finite number > 0, got {self.stop_radius_m}")
        if self.stop_signal == "goal_head" and self.goal_auxiliary_weight <= 0:
            raise ValueError("stop_signal 'goal_head' needs a goal head (goal_auxiliary_weight > 0)")
        if self.goal_stop_fallback and self.stop_signal != "goal_head":
            raise ValueError("goal_stop_fallback falls back from the goal head's stop to the distance head's: "
                             "it needs stop_signal 'goal_head'")
        if not (self.goal_seen_m > 0 and math.isfinite(self.goal_seen_m)):
            raise ValueError(f"goal_seen_m must be a finite number > 0, got {self.goal_seen_m}")
        if not (self.goal_stop_m > 0 and math.isfinite(self.goal_stop_m)) or self.stop_consecutive < 1:
            raise ValueError(f"goal_stop_m must be a finite number > 0 and stop_consecutive >= 1, got "
                             f"{self.goal_stop_m}, {self.stop_consecutive}")


RESEARCH_FIELDS = tuple(f.name for f in fields(ResearchConfig) if f.name not in DifNavConfig.field_names())


def research_defaults() -> dict:
    """Each research field's default: the value under which the lever does nothing."""
    return {f.name: f.default for f in fields(ResearchConfig) if f.name in RESEARCH_FIELDS}
