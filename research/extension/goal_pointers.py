"""Pointer goal heads (research.extension; config.goal_head_kind): the goal, or the thing the
instruction names, as a choice among the panorama's views. Both have the product GoalHead's
interface (target_key, target_source, forward, loss, bearing_error_deg, distance_target).

- "view_pointer" (GoalPointerHead): the goal's bearing as a choice among the panorama's views.
  Each current view token (after the cross-modal layers), with S_t added, attends to the
  instruction tokens, and an MLP per view gives a logit, a bearing offset within the view and
  the goal's distance as seen in that view. The prediction is the softmax-weighted mean over
  views. Trained with cross-entropy on the view nearest the true bearing, the offset and
  distance of that view, and the mean distance. Why: the cached view features tell the named
  objects apart (probes/probe_views.py) while S_t, one pooled vector, does not locate the goal on
  new routes; a pointer asks each view "is the instruction's goal here?", the form in which the
  views hold the answer.
- "landmark_pointer" (LandmarkPointerHead): the same pointer, aimed at the thing the
  instruction's last clause names (the white fridge, the doorway of the kitchen) instead of the
  goal point, with one more choice, "not in sight". Its target is perceptual: the named thing in
  a view, or not in any (research.landmarks: line of sight in the scene), where the goal point is
  mostly behind walls. The distance it reports is the landmark's when in sight and GOAL_SCALE_M
  otherwise, so stop_signal "goal_head" reads "the named thing is in sight within goal_stop_m".
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from difnav_policy.history import GOAL_SCALE_M
from difnav_policy.model.distance_head import mlp
from difnav_policy.model.goal_head import GoalHead, wrap_angle
from difnav_policy.model.state_encoder import EncodedState

from .config import ResearchConfig


def nearest_view(headings: torch.Tensor, bearing: torch.Tensor) -> torch.Tensor:
    """[B] index of the view whose heading [B, V] is nearest each bearing [B] (radians)."""
    return wrap_angle(headings.float() - bearing[:, None]).abs().argmin(dim=1)


def build_goal_head(config: ResearchConfig, rgb_dim: int | None = None) -> nn.Module | None:
    """The config's goal head; None at goal_auxiliary_weight 0 (the paper's model). rgb_dim: the
    frozen RGB features' width, for the pointers that read them (goal_head_view_features)."""
    if config.goal_auxiliary_weight <= 0:
        return None
    if config.goal_head_kind == "mlp":
        return GoalHead(config)
    if config.goal_head_view_features and rgb_dim is None:
        raise ValueError("goal_head_view_features needs the RGB features' width (rgb_dim)")
    pointer = GoalPointerHead if config.goal_head_kind == "view_pointer" else LandmarkPointerHead
    return pointer(config, rgb_dim if config.goal_head_view_features else None)


class GoalPointerHead(nn.Module):
    """The goal as a pointer over the current panorama's views (goal_head_kind "view_pointer")."""

    target_key = "goal"
    target_source = GoalHead.target_source
    squash = staticmethod(torch.tanh)  # the offset within a view, as a fraction of half a view
    bearing_error_deg = staticmethod(GoalHead.bearing_error_deg)
    distance_target = staticmethod(GoalHead.distance_target)

    def __init__(self, config: ResearchConfig, rgb_dim: int | None = None):
        super().__init__()
        d = config.hidden_size
        self.state_proj = nn.Linear(d, d)
        # Its own reading of each view's frozen RGB features (goal_head_view_features), beside the
        # view token that the encoder shaped for the waypoint.
        self.feature_proj = None if rgb_dim is None else nn.Sequential(nn.LayerNorm(rgb_dim), nn.Linear(rgb_dim, d))
        self.norm_q = nn.LayerNorm(d)
        self.norm_kv = nn.LayerNorm(d)
        self.attend = nn.MultiheadAttention(d, config.num_heads, dropout=config.dropout, batch_first=True)
        self.per_view = mlp((d, *config.goal_mlp, 3))

    def views(self, encoded: EncodedState) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Per view [B, V]: the logit that the goal lies in it, its bearing [rad] and distance / GOAL_SCALE_M."""
        query = encoded.panorama + self.state_proj(encoded.state)[:, None]
        if self.feature_proj is not None:
            if encoded.view_features is None:
                raise ValueError("this goal head reads the views' RGB features; the encoded state has none")
            query = query + self.feature_proj(encoded.view_features.float())
        kv = self.norm_kv(encoded.instruction)
        attn, _ = self.attend(self.norm_q(query), kv, kv, key_padding_mask=encoded.instruction_pad,
                              need_weights=False)
        out = self.per_view(query + attn)
        half_view = math.pi / encoded.headings.shape[1]
        bearing = encoded.headings.float() + half_view * self.squash(out[..., 1])
        return out[..., 0], bearing, torch.sigmoid(out[..., 2])

    def forward(self, encoded: EncodedState) -> torch.Tensor:
        logits, bearing, distance = self.views(encoded)
        p = logits.softmax(dim=-1)
        return torch.stack([(p * bearing.cos()).sum(-1), (p * bearing.sin()).sum(-1), (p * distance).sum(-1)], dim=-1)

    def loss(self, encoded: EncodedState, goal: torch.Tensor) -> torch.Tensor:
        unit, distance, weight = GoalHead.targets(goal)
        logits, bearing, view_distance = self.views(encoded)
        truth = torch.atan2(unit[:, 1], unit[:, 0])
        nearest = nearest_view(encoded.headings, truth)
        rows = torch.arange(goal.shape[0], device=goal.device)
        choice = F.cross_entropy(logits, nearest, reduction="none")
        offset = wrap_angle(bearing[rows, nearest] - truth) ** 2
        pointed = ((choice + offset) * weight).sum() / weight.sum().clamp_min(1.0)
        mean_distance = (logits.softmax(dim=-1) * view_distance).sum(-1)
        distance_loss = ((view_distance[rows, nearest] - distance) ** 2 + (mean_distance - distance) ** 2).mean()
        return pointed + distance_loss


class LandmarkPointerHead(GoalPointerHead):
    """The instruction's named goal landmark as a pointer over the views, or "not in sight"
    (goal_head_kind "landmark_pointer"). Input batch key "landmark": [B, 4] =
    (forward, left, distance) / GOAL_SCALE_M and 1.0 where in sight (research.landmarks.targets)."""

    target_key = "landmark"
    target_source = "the dataset folders the bags were recorded in: --scene-dirs of research.extension.train"
    # A saturated tanh stops the offset's gradient for good (seen with goal_head_view_features: the
    # offset stuck at a view's edge); softsign's tail decays polynomially and recovers.
    squash = staticmethod(F.softsign)

    def __init__(self, config: ResearchConfig, rgb_dim: int | None = None):
        super().__init__(config, rgb_dim)
        self.unseen = mlp((config.hidden_size, *config.goal_mlp, 1))

    def choices(self, encoded: EncodedState) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Logits [B, V + 1] (the views, then "not in sight"), bearings [B, V], distances [B, V]."""
        logits, bearing, distance = self.views(encoded)
        return torch.cat([logits, self.unseen(encoded.state)], dim=-1), bearing, distance

    def forward(self, encoded: EncodedState) -> torch.Tensor:
        logits, bearing, distance = self.choices(encoded)
        p = logits.softmax(dim=-1)
        pv, unseen = p[:, :-1], p[:, -1]
        return torch.stack([(pv * bearing.cos()).sum(-1), (pv * bearing.sin()).sum(-1),
                            (pv * distance).sum(-1) + unseen], dim=-1)

    @staticmethod
    def _check(landmark: torch.Tensor) -> torch.Tensor:
        if landmark.dim() != 2 or landmark.shape[1] != 4:
            raise ValueError(f"landmark must be [B, 4] (forward, left, distance / {GOAL_SCALE_M} m, "
                             f"in sight), got {tuple(landmark.shape)}")
        return landmark.float()

    def loss(self, encoded: EncodedState, landmark: torch.Tensor) -> torch.Tensor:
        landmark = self._check(landmark)
        seen = landmark[:, 3] > 0.5
        unit, distance, _ = GoalHead.targets(landmark[:, :3])
        logits, bearing, view_distance = self.choices(encoded)
        truth = torch.atan2(unit[:, 1], unit[:, 0])
        nearest = nearest_view(encoded.headings, truth)
        target = torch.where(seen, nearest, torch.full_like(nearest, logits.shape[1] - 1))
        choice = F.cross_entropy(logits, target)
        rows = torch.arange(landmark.shape[0], device=landmark.device)
        where = seen.float()
        offset = wrap_angle(bearing[rows, nearest] - truth) ** 2
        located = offset + (view_distance[rows, nearest] - distance) ** 2
        return choice + (located * where).sum() / where.sum().clamp_min(1.0)

    @staticmethod
    def bearing_error_deg(prediction: torch.Tensor, landmark: torch.Tensor) -> torch.Tensor:
        """As GoalHead's, for landmarks in sight; NaN elsewhere."""
        landmark = LandmarkPointerHead._check(landmark)
        error = GoalHead.bearing_error_deg(prediction, landmark[:, :3])
        return torch.where(landmark[:, 3] > 0.5, error, torch.full_like(error, math.nan))

    @staticmethod
    def distance_target(landmark: torch.Tensor) -> torch.Tensor:
        """The landmark's distance where in sight, 1.0 (GOAL_SCALE_M) elsewhere."""
        landmark = LandmarkPointerHead._check(landmark)
        return torch.where(landmark[:, 3] > 0.5, landmark[:, 2].clamp(0.0, 1.0), torch.ones_like(landmark[:, 2]))
