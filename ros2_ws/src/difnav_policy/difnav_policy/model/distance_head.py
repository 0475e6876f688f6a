"""Temporal distance predictor f_d(S_t) and the stop rule.

stop_mode "distance" (DifNav's default): an MLP on S_t outputs a logit whose sigmoid is the
normalised distance to the goal, target clip(d / distance_norm_m, 0, 1), loss MSE; the agent stops
when the prediction < stop_threshold. "classification": the same MLP gives the logit of the
expert's stop label (BCE), stop when p > stop_probability; "weighted_classification": BCE with
pos_weight stop_pos_weight for the rare stop label. For a single stop rule in every mode, the
stop score is the normalised distance, or 1 - p for the classification modes, and the agent
stops when stop_score < threshold.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .config import DifNavConfig


def mlp(dims: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(dims) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class DistanceHead(nn.Module):
    def __init__(self, config: DifNavConfig):
        super().__init__()
        self.mode = config.stop_mode
        self.distance_norm_m = config.distance_norm_m
        self.pos_weight = config.stop_pos_weight
        self.net = mlp((config.hidden_size, *config.distance_mlp, 1))
        self.threshold = config.stop_threshold if self.mode == "distance" else 1.0 - config.stop_probability

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        """Logit [B]."""
        return self.net(state).squeeze(-1)

    def loss(self, logit: torch.Tensor, distance_m: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
        if self.mode == "distance":
            target = (distance_m.float() / self.distance_norm_m).clamp(0.0, 1.0)
            return F.mse_loss(torch.sigmoid(logit), target)
        pos_weight = None
        if self.mode == "weighted_classification":
            pos_weight = torch.tensor(self.pos_weight, device=logit.device)
        return F.binary_cross_entropy_with_logits(logit, stop.float(), pos_weight=pos_weight)

    def decide(self, logit: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(predicted distance in metres (NaN for classification modes), stop score, stop)."""
        p = torch.sigmoid(logit)
        if self.mode == "distance":
            score = p
            metres = p * self.distance_norm_m
        else:
            score = 1.0 - p
            metres = torch.full_like(p, float("nan"))
        return metres, score, score < self.threshold
