"""The auxiliary goal head: where the goal lies in the agent frame (not in the paper; the
bundled checkpoint trains one, config.goal_auxiliary_weight).

A training target; at inference the head only reports its distance. An MLP on S_t predicts the
goal's bearing in the agent frame as a unit vector (cos, sin) and its straight-line distance /
GOAL_SCALE_M. The goal is not observed at test time, so the state can only meet this target by
reading the instruction against the panorama and the history; the loss gives every sample a
grounding target, while the waypoint loss asks for the instruction only at the few decisions
where the route is not obvious from the images (first decisions, turns). The diffusion head
reads the same S_t, so what the state learns here is available to the waypoints without a
change to the paper's inference path.

A goal head takes the state encoder's EncodedState and returns a [B, 3] prediction; target_key
names the batch key its loss reads and target_source where a training batch gets it (research/
adds other heads with the same interface).

Input batch key "goal": [B, 3] = (forward, left, distance) / GOAL_SCALE_M in the agent frame
(history.goal_vector). The bearing term is left out where the goal is closer than
min_bearing_distance_m (the bearing is undefined at the goal).
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn

from ..history import GOAL_SCALE_M
from .config import DifNavConfig
from .distance_head import mlp
from .state_encoder import EncodedState

MIN_BEARING_DISTANCE_M = 0.5


def wrap_angle(angle: torch.Tensor) -> torch.Tensor:
    """Angles [rad] wrapped to [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


class GoalHead(nn.Module):
    target_key = "goal"
    target_source = "the episode records"  # where a training batch's target_key comes from

    def __init__(self, config: DifNavConfig):
        super().__init__()
        self.net = mlp((config.hidden_size, *config.goal_mlp, 3))

    def forward(self, encoded: EncodedState) -> torch.Tensor:
        """[B, 3]: (cos, sin) of the predicted bearing (not normalised) and distance / GOAL_SCALE_M."""
        return self.net(encoded.state)

    @staticmethod
    def targets(goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(unit bearing [B, 2], distance / GOAL_SCALE_M clipped to [0, 1] [B], bearing weight [B])."""
        if goal.dim() != 2 or goal.shape[1] != 3:
            raise ValueError(f"goal must be [B, 3] (forward, left, distance) / {GOAL_SCALE_M} m, "
                             f"got {tuple(goal.shape)}")
        goal = goal.float()
        planar = goal[:, :2]
        norm = planar.norm(dim=1)
        bearing = planar / norm.clamp_min(1e-6)[:, None]
        weight = (norm * GOAL_SCALE_M >= MIN_BEARING_DISTANCE_M).float()
        return bearing, goal[:, 2].clamp(0.0, 1.0), weight

    def loss(self, encoded: EncodedState, goal: torch.Tensor) -> torch.Tensor:
        prediction = self(encoded)
        bearing, distance, weight = self.targets(goal)
        bearing_err = ((prediction[:, :2] - bearing) ** 2).sum(dim=1)
        bearing_loss = (bearing_err * weight).sum() / weight.sum().clamp_min(1.0)
        distance_loss = ((prediction[:, 2] - distance) ** 2).mean()
        return bearing_loss + distance_loss

    @staticmethod
    def bearing_error_deg(prediction: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Absolute bearing error [deg] per sample; NaN where the goal is too close for a bearing."""
        bearing, _, weight = GoalHead.targets(goal)
        predicted = torch.atan2(prediction[:, 1], prediction[:, 0])
        truth = torch.atan2(bearing[:, 1], bearing[:, 0])
        diff = wrap_angle(predicted - truth)
        return torch.where(weight > 0, diff.abs().rad2deg(), torch.full_like(diff, math.nan))

    @staticmethod
    def distance_target(goal: torch.Tensor) -> torch.Tensor:
        """[B] the distance / GOAL_SCALE_M that forward()[:, 2] should report."""
        return goal[:, 2].float().clamp(0.0, 1.0)
