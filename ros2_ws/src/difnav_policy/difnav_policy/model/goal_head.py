"""Auxiliary goal predictors: where the goal lies in the agent frame (not in the paper).

A training target (inference reads it only for config.stop_signal "goal_head"). An MLP on S_t
predicts the goal's bearing in the agent frame as a unit vector (cos, sin) and its
straight-line distance / goal_scale. The goal is not observed at test time,
so the state can only meet this target by reading the instruction against the panorama and
the history; the loss gives every sample a grounding target, while the waypoint loss asks for
the instruction only at the few decisions where the route is not obvious from the images
(first decisions, turns). The diffusion head reads the same S_t, so what the state learns here
is available to the waypoints without a change to the paper's inference path.

Three forms (config.goal_head_kind):
- "mlp" (GoalHead): an MLP on S_t alone.
- "view_pointer" (GoalPointerHead): the goal's bearing as a choice among the panorama's views.
  Each current view token (after the cross-modal layers), with S_t added, attends to the
  instruction tokens, and an MLP per view gives a logit, a bearing offset within the view and
  the goal's distance as seen in that view. The prediction is the softmax-weighted mean over
  views. Trained with cross-entropy on the view nearest the true bearing, the offset and
  distance of that view, and the mean distance. Why: the cached view features tell the named
  objects apart (docs/probe_views.md) while S_t, one pooled vector, does not locate the goal on
  new routes (docs/diagnosis.md, item 30); a pointer asks each view "is the instruction's
  goal here?", the form in which the views hold the answer.

- "landmark_pointer" (LandmarkPointerHead): the same pointer, aimed at the thing the
  instruction's last clause names (the white fridge, the doorway of the kitchen) instead of the
  goal point, with one more choice, "not in sight". Its target is perceptual: the named thing in
  a view, or not in any (data.landmarks: line of sight in the scene), where the goal point is
  mostly behind walls. The distance it reports is the landmark's when in sight and GOAL_SCALE_M
  otherwise, so stop_signal "goal_head" reads "the named thing is in sight within goal_stop_m".

All take the state encoder's EncodedState and return the same [B, 3] prediction; target_key
names the batch key their loss reads.

Input batch key "goal": [B, 3] = (forward, left, distance) / GOAL_SCALE_M in the agent frame
(history.goal_vector). The bearing term is left out where the goal is closer than
min_bearing_distance_m (the bearing is undefined at the goal).
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..history import GOAL_SCALE_M
from .config import DifNavConfig
from .distance_head import mlp
from .state_encoder import EncodedState

MIN_BEARING_DISTANCE_M = 0.5


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def nearest_view(headings: torch.Tensor, bearing: torch.Tensor) -> torch.Tensor:
    """[B] index of the view whose heading [B, V] is nearest each bearing [B] (radians)."""
    return _wrap(headings.float() - bearing[:, None]).abs().argmin(dim=1)


def build_goal_head(config: DifNavConfig, rgb_dim: int | None = None) -> "GoalHead | GoalPointerHead | None":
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
        diff = _wrap(predicted - truth)
        return torch.where(weight > 0, diff.abs().rad2deg(), torch.full_like(diff, math.nan))

    @staticmethod
    def distance_target(goal: torch.Tensor) -> torch.Tensor:
        """[B] the distance / GOAL_SCALE_M that forward()[:, 2] should report."""
        return goal[:, 2].float().clamp(0.0, 1.0)


class GoalPointerHead(nn.Module):
    """The goal as a pointer over the current panorama's views (goal_head_kind "view_pointer")."""

    target_key = "goal"
    target_source = GoalHead.target_source
    squash = staticmethod(torch.tanh)  # the offset within a view, as a fraction of half a view
    bearing_error_deg = staticmethod(GoalHead.bearing_error_deg)
    distance_target = staticmethod(GoalHead.distance_target)

    def __init__(self, config: DifNavConfig, rgb_dim: int | None = None):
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
        offset = _wrap(bearing[rows, nearest] - truth) ** 2
        pointed = ((choice + offset) * weight).sum() / weight.sum().clamp_min(1.0)
        mean_distance = (logits.softmax(dim=-1) * view_distance).sum(-1)
        distance_loss = ((view_distance[rows, nearest] - distance) ** 2 + (mean_distance - distance) ** 2).mean()
        return pointed + distance_loss


class LandmarkPointerHead(GoalPointerHead):
    """The instruction's named goal landmark as a pointer over the views, or "not in sight"
    (goal_head_kind "landmark_pointer"). Input batch key "landmark": [B, 4] =
    (forward, left, distance) / GOAL_SCALE_M and 1.0 where in sight (data.landmarks)."""

    target_key = "landmark"
    target_source = "the dataset folders the bags were recorded in: TrainConfig.scene_dirs"
    # A saturated tanh stops the offset's gradient for good (seen with goal_head_view_features: the
    # offset stuck at a view's edge); softsign's tail decays polynomially and recovers.
    squash = staticmethod(F.softsign)

    def __init__(self, config: DifNavConfig, rgb_dim: int | None = None):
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
        offset = _wrap(bearing[rows, nearest] - truth) ** 2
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
