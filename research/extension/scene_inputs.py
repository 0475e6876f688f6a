"""The per-decision inputs a research policy reads from the dataset's scenes (the landmark
pointer's targets, the diagnosis controls' landmark rows and stated goals): SceneInputs attaches
them to the records of a training (difnav_policy.training.train's prepare_records)."""

from __future__ import annotations

import os
from typing import Sequence

from ..landmarks.targets import attach_landmarks, attach_stated_goals


def reads_landmarks(policy) -> bool:
    """Whether the policy needs the goal landmark's rows: a landmark pointer's targets, or the
    perfect-detector control's input."""
    config = policy.config
    return (getattr(policy.goal_head, "target_key", None) == "landmark"
            or (getattr(config, "privileged_goal", False) and config.privileged_goal_point == "landmark_in_sight"))


def reads_stated_goal(policy) -> bool:
    """Whether the policy's state reads the point the instruction names."""
    config = policy.config
    return getattr(config, "privileged_goal", False) and config.privileged_goal_point == "stated"


class SceneInputs:
    """prepare_records(policy, records): the scene inputs this policy reads, from dataset_dirs
    (the datasets the bags were recorded in); a clear error when it needs them and none are given."""

    def __init__(self, dataset_dirs: Sequence[str | os.PathLike] = ()):
        self.dataset_dirs = [os.fspath(d) for d in dataset_dirs]

    def needed(self, policy) -> bool:
        return reads_landmarks(policy) or reads_stated_goal(policy)

    def check(self, policy) -> None:
        if self.needed(policy) and not self.dataset_dirs:
            raise ValueError("goal_head_kind 'landmark_pointer' and privileged_goal_point 'landmark_in_sight' or "
                             "'stated' read the dataset's scenes: give the dataset folders the bags were recorded "
                             "in (--scene-dirs)")

    def __call__(self, policy, records) -> None:
        self.check(policy)
        if reads_landmarks(policy):
            attach_landmarks(records, self.dataset_dirs)
        if reads_stated_goal(policy):
            attach_stated_goals(records, self.dataset_dirs)
