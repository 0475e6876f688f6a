"""ResearchAgent: NavigatorAgent for ResearchPolicy checkpoints. It takes the diagnosis controls'
inputs (the episode's goal, the point its instruction names, the named landmark's row at each
pose; only in-process evaluation has them: research.extension.rollout) and runs the stop over
decisions (stop_consecutive, goal_stop_fallback: episode_stop.EpisodeStop)."""

from __future__ import annotations

import math

import numpy as np
import torch

from difnav_policy.agent import NavigatorAgent
from difnav_policy.history import goal_vector

from ..landmarks.targets import LANDMARK_KEY, STATED_GOAL_KEY
from .episode_stop import EpisodeStop
from .model import ResearchPolicy


class ResearchAgent(NavigatorAgent):
    def __init__(self, policy: ResearchPolicy, *args, **kwargs):
        if not isinstance(policy, ResearchPolicy):
            raise TypeError(f"ResearchAgent needs a ResearchPolicy (load_research_checkpoint), got {type(policy).__name__}")
        super().__init__(policy, *args, **kwargs)
        self.goal: np.ndarray | None = None
        self.stated_goal: np.ndarray | None = None
        self._landmark = None
        self._stop = EpisodeStop(self.config.stop_consecutive, self.config.goal_stop_fallback, self.config.goal_seen_m)

    def reset(self, instruction: str, seed: int | None = None, *, goal=None, stated_goal=None) -> None:
        """goal: world (x, y, z) of the episode's goal, for a privileged_goal checkpoint.
        stated_goal: world (x, y, z) of the point the instruction names, for privileged_goal_point
        "stated"."""
        point = self.config.privileged_goal_point
        needed = {"goal": goal, "stated": stated_goal}.get(point, True)  # landmark_in_sight: decide() gets it
        if self.config.privileged_goal and needed is None:
            what = "the point its instruction names" if point == "stated" else "the episode's goal"
            raise ValueError(f"this checkpoint is a point-goal diagnosis control (privileged_goal): "
                             f"it needs {what}, which only in-process evaluation gives")
        super().reset(instruction, seed=seed)
        self.goal = None if goal is None else np.asarray(goal, dtype=np.float64).reshape(3)
        self.stated_goal = None if stated_goal is None else np.asarray(stated_goal, dtype=np.float64).reshape(3)
        self._stop.reset()

    def decide(self, rgb, depth, headings, pose, landmark=None):
        """landmark: the named landmark's row at this pose (research.landmarks.targets.LandmarkSight),
        for privileged_goal_point "landmark_in_sight"."""
        if self.config.privileged_goal and self.config.privileged_goal_point == "landmark_in_sight" \
                and landmark is None and self._instr is not None:
            raise ValueError("this checkpoint is a perfect-landmark-detector control: it needs the named "
                             "landmark's row at every decision, which only in-process evaluation gives")
        self._landmark = landmark
        try:
            return super().decide(rgb, depth, headings, pose)
        finally:
            self._landmark = None

    def policy_batch(self, feats, headings, pose) -> dict:
        batch = super().policy_batch(feats, headings, pose)
        if self.goal is not None:
            batch["goal"] = torch.tensor([goal_vector(self.goal, pose)], dtype=torch.float32)
        if self.stated_goal is not None:
            batch[STATED_GOAL_KEY] = torch.tensor([goal_vector(self.stated_goal, pose)], dtype=torch.float32)
        if self._landmark is not None:
            batch[LANDMARK_KEY] = torch.as_tensor(np.asarray(self._landmark, dtype=np.float32)).reshape(1, -1)
        return batch

    def episode_stops(self, out) -> bool:
        goal_distance = math.nan if out.goal_distance is None else float(out.goal_distance[0])
        head_stop = out.distance_head_stop is not None and bool(out.distance_head_stop[0])
        return self._stop.update(bool(out.stop[0]), head_stop, goal_distance)
