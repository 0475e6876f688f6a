"""ResearchRollout: in-process episodes (difnav_policy.evaluation.in_process) that give a
ResearchAgent the diagnosis controls' inputs, which only the simulator core knows: the episode's
goal, the point its instruction names and the named landmark's row at every pose."""

from __future__ import annotations

import numpy as np

from difnav_policy.evaluation.in_process import InProcessRollout

from ..landmarks.scenes import LandmarkVisibility, stated_goal
from ..landmarks.targets import LandmarkSight


class ResearchRollout(InProcessRollout):
    def __init__(self, env, agent=None, options=None):
        super().__init__(env, agent, options)
        self._visibility = None  # (scene id, LandmarkVisibility) of the last episode's scene
        self._sight = None

    def _landmark_sight(self, episode):
        """The named landmark's sight for a perfect-detector control only (None otherwise)."""
        config = self.agent.config
        if not (config.privileged_goal and config.privileged_goal_point == "landmark_in_sight"):
            return None
        scene = self.env.scene
        if scene is None or scene.annotations is None:
            raise ValueError(f"episode {episode.episode_id}: its scene has no annotations, so the "
                             "perfect-landmark-detector control cannot run it")
        if self._visibility is None or self._visibility[0] != episode.scene_id:
            self._visibility = (episode.scene_id, LandmarkVisibility(scene.mesh))
        return LandmarkSight(scene, episode.goal_position, self._visibility[1])

    def _stated_goal(self, episode):
        """The point the episode's instruction names, for a stated-goal control only (None otherwise)."""
        config = self.agent.config
        if not (config.privileged_goal and config.privileged_goal_point == "stated"):
            return None
        scene = self.env.scene
        point = stated_goal(None if scene is None else scene.annotations, episode.goal_position)
        if point is None:
            raise ValueError(f"episode {episode.episode_id}: its instruction names no annotated place, "
                             "so the stated-goal control cannot run it")
        return point

    def start_agent(self, episode, seed: int) -> None:
        self.agent.reset(episode.instruction, seed=seed, goal=np.asarray(episode.goal_position, dtype=np.float64),
                         stated_goal=self._stated_goal(episode))
        self._sight = self._landmark_sight(episode)

    def agent_decision(self, frame, pose):
        return self.agent.decide(frame.rgb, frame.depth, frame.headings, pose,
                                 landmark=None if self._sight is None else self._sight.row(pose))
