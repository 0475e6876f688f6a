"""Low-level discrete baseline (CMA-style, VLN-CE's action space): STOP, FORWARD forward_step_m,
TURN_LEFT / TURN_RIGHT turn_angle_deg, one classifier on S_t trained with cross-entropy.

It learns from the same episode bags as DifNav: the label of a decision is derived from the
expert waypoint in the agent frame (STOP when the expert stops; a turn toward the waypoint when
it lies more than half a turn off the heading; FORWARD otherwise), so the two policies differ
only in their action space and head.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

STOP, FORWARD, TURN_LEFT, TURN_RIGHT = range(4)
ACTION_NAMES = ("STOP", "FORWARD", "TURN_LEFT", "TURN_RIGHT")


def discrete_labels(action: torch.Tensor, stop: torch.Tensor, turn_angle_rad: float) -> torch.Tensor:
    """Expert waypoint offsets [B, horizon, 2] (x forward, y left, metres; the first waypoint
    counts) and stop labels [B] -> action indices [B] (long)."""
    if action.dim() != 3 or action.shape[-1] != 2:
        raise ValueError(f"action must be [B, horizon, 2], got {tuple(action.shape)}")
    first = action[:, 0].float()
    bearing = torch.atan2(first[:, 1], first[:, 0])
    half = 0.5 * float(turn_angle_rad)
    labels = torch.full(bearing.shape, FORWARD, dtype=torch.long, device=action.device)
    labels[bearing > half] = TURN_LEFT
    labels[bearing < -half] = TURN_RIGHT
    labels[stop.to(action.device).bool()] = STOP
    return labels


def action_motion(actions: torch.Tensor, forward_step_m: float, turn_angle_rad: float):
    """Action indices [B] -> (waypoint offset [B, 2] in the agent frame, heading change [B] rad).
    Turns and STOP keep the position; only FORWARD moves."""
    offset = torch.zeros(actions.shape[0], 2, device=actions.device)
    offset[actions == FORWARD, 0] = float(forward_step_m)
    turn = torch.zeros(actions.shape[0], device=actions.device)
    turn[actions == TURN_LEFT] = float(turn_angle_rad)
    turn[actions == TURN_RIGHT] = -float(turn_angle_rad)
    return offset, turn


class DiscreteActionHead(nn.Module):
    def __init__(self, cond_dim: int, hidden: int, forward_step_m: float, turn_angle_deg: float):
        super().__init__()
        self.forward_step_m = float(forward_step_m)
        self.turn_angle_rad = math.radians(turn_angle_deg)
        self.net = nn.Sequential(nn.Linear(cond_dim, hidden), nn.Mish(), nn.Linear(hidden, len(ACTION_NAMES)))

    def forward(self, cond: torch.Tensor) -> torch.Tensor:
        """Action logits [B, 4] in ACTION_NAMES order."""
        return self.net(cond)

    def loss(self, cond: torch.Tensor, action_m: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
        """Cross-entropy against the labels derived from the expert waypoint (metres) and stop."""
        return F.cross_entropy(self.forward(cond), discrete_labels(action_m, stop, self.turn_angle_rad))

    @torch.no_grad()
    def act(self, cond: torch.Tensor):
        """(action indices [B], waypoint offset [B, 2] m, heading change [B] rad, stop margin [B]:
        the best moving action's probability minus p(STOP), < 0 exactly when STOP is chosen)."""
        probs = torch.softmax(self.forward(cond), dim=-1)
        margin = probs[:, STOP + 1:].amax(dim=-1) - probs[:, STOP]
        moving = probs[:, STOP + 1:].argmax(dim=-1) + STOP + 1
        actions = torch.where(margin < 0, torch.full_like(moving, STOP), moving)
        offset, turn = action_motion(actions, self.forward_step_m, self.turn_angle_rad)
        return actions, offset, turn, margin
