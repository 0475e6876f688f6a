"""Regression baseline: an MLP from S_t to the normalised waypoint(s), trained with MSE.

One deterministic output per state: for a multi-modal target it learns the conditional mean.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


class RegressionHead(nn.Module):
    def __init__(self, cond_dim: int, horizon: int = 1, action_dim: int = 2, hidden: int = 256):
        super().__init__()
        self.horizon = horizon
        self.action_dim = action_dim
        self.net = nn.Sequential(
            nn.Linear(cond_dim, hidden), nn.Mish(), nn.Linear(hidden, hidden), nn.Mish(),
            nn.Linear(hidden, horizon * action_dim),
        )

    def forward(self, cond: torch.Tensor) -> torch.Tensor:
        return self.net(cond).view(-1, self.horizon, self.action_dim)

    def loss(self, cond: torch.Tensor, action_norm: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        if action_norm.shape[1:] != (self.horizon, self.action_dim):
            raise ValueError(
                f"action_norm must be [B, {self.horizon}, {self.action_dim}], got {tuple(action_norm.shape)}"
            )
        return F.mse_loss(self.forward(cond), action_norm)

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, num_samples: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """The single prediction repeated num_samples times: [B, N, horizon, action_dim]."""
        out = self.forward(cond).clamp(-1.0, 1.0)
        return out[:, None].expand(-1, num_samples, -1, -1).contiguous()
