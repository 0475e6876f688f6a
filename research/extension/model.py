"""ResearchPolicy: DifNavPolicy with the experiment levers and diagnosis controls of
ResearchConfig, each implemented by overriding one of the product's extension points.

- ResearchStateEncoder: privileged_goal (current_point_inputs) and detach_history_panoramas
  (pooled_panoramas). The extra weights keep their old names (state_encoder.goal_proj...), so
  checkpoints written before the split load unchanged.
- ResearchDistanceHead: stop_mode "within_radius" (loss).
- ResearchPolicy: the pointer goal heads (build_goal_head), stop_signal "goal_head"
  (stop_decision), and ResearchActOutput, which also carries the distance head's own stop for
  the agent's goal_stop_fallback (research.extension.agent).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from difnav_policy.history import GOAL_DIM
from difnav_policy.model.distance_head import DistanceHead
from difnav_policy.model.policy import ActOutput, DifNavPolicy
from difnav_policy.model.state_encoder import LinearLN, StateEncoder

from ..landmarks.targets import LANDMARK_DIM, LANDMARK_KEY, STATED_GOAL_KEY
from .config import ResearchConfig
from .goal_pointers import build_goal_head

# privileged_goal_point -> (the batch key of its input, its width)
PRIVILEGED_INPUTS = {"goal": ("goal", GOAL_DIM), "stated": (STATED_GOAL_KEY, GOAL_DIM),
                     "landmark_in_sight": (LANDMARK_KEY, LANDMARK_DIM)}


class ResearchStateEncoder(StateEncoder):
    def __init__(self, config: ResearchConfig, rgb_dim: int, depth_feature_dim: int | None = None):
        super().__init__(config, rgb_dim, depth_feature_dim)
        self.goal_key, self.goal_dim = PRIVILEGED_INPUTS[config.privileged_goal_point]
        self.goal_proj = LinearLN(self.goal_dim, config.hidden_size) if config.privileged_goal else None

    def current_point_inputs(self, batch: dict[str, torch.Tensor], b: int) -> list[torch.Tensor]:
        """The product's terms, then LN(W_g point) of the privileged point: the goal vector of the
        episode's goal or of the point the instruction names, or the landmark's row while it is
        in sight (zeros otherwise: out of sight, its place is not given)."""
        terms = super().current_point_inputs(batch, b)
        if self.goal_proj is not None:
            value = self.current_input(batch, self.goal_key, b, self.goal_dim, "privileged_goal")
            if self.goal_key == LANDMARK_KEY:
                value = value * value[:, 3:4]
            terms.append(self.goal_proj(value))
        return terms

    def pooled_panoramas(self, rgb, depth, headings, hist_mask):
        """With detach_history_panoramas, while training with gradients: the past panoramas'
        Avg(O') is computed without gradient."""
        if not (self.config.detach_history_panoramas and self.training and torch.is_grad_enabled()
                and hist_mask.shape[1]):
            return super().pooled_panoramas(rgb, depth, headings, hist_mask)
        pano_now = self.encode_panoramas(rgb[:, 0].float(), depth[:, 0].float(), headings)
        with torch.no_grad():
            past = self._panoramas(rgb[:, 1:], depth[:, 1:], headings, hist_mask).mean(dim=2)
        return pano_now, torch.cat([pano_now.mean(dim=1, keepdim=True), past], dim=1)


class ResearchDistanceHead(DistanceHead):
    def __init__(self, config: ResearchConfig):
        super().__init__(config)
        self.radius_m = config.stop_radius_m

    def loss(self, logit: torch.Tensor, distance_m: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
        if self.mode == "within_radius":
            return F.binary_cross_entropy_with_logits(logit, (distance_m.float() < self.radius_m).float())
        return super().loss(logit, distance_m, stop)


@dataclass
class ResearchActOutput(ActOutput):
    distance_head_stop: torch.Tensor | None = None  # [B] bool: the distance head's own stop, whatever the stop signal


class ResearchPolicy(DifNavPolicy):
    config_class = ResearchConfig
    state_encoder_class = ResearchStateEncoder
    distance_head_class = ResearchDistanceHead
    output_class = ResearchActOutput

    def build_goal_head(self, config: ResearchConfig, rgb_dim: int):
        return build_goal_head(config, rgb_dim)

    def stop_decision(self, batch, encoded) -> dict:
        """By config.stop_signal; over decisions (stop_consecutive, goal_stop_fallback) the
        research agent's EpisodeStop decides."""
        decision = super().stop_decision(batch, encoded)
        decision["distance_head_stop"] = decision["stop"]
        if self.config.stop_signal == "goal_head":
            score, threshold = decision["goal_distance"], float(self.config.goal_stop_m)
            decision.update(stop_score=score, threshold=threshold, stop=score < threshold)
        return decision

    def set_stop_threshold(self, threshold: float) -> None:
        if self.config.stop_signal != "distance_head":
            raise ValueError(f"the stop threshold is the distance head's; this checkpoint stops on its goal head "
                             f"(stop_signal '{self.config.stop_signal}', goal_stop_m {self.config.goal_stop_m})")
        super().set_stop_threshold(threshold)
