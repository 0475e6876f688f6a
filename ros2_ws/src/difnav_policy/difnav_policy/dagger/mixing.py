"""The DAgger mixing rule of the paper (Eq. DAgger): at every decision the expert's label is
executed with probability alpha, the policy's own action otherwise. The label is recorded either
way, so every visited state gets an expert label for training.

A missing label (oracle timeout or error) never becomes a silently wrong one: the policy's
action runs and the decision is marked label_valid = False.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Action:
    """A waypoint goal in the odom frame, or a stop (waypoint then unused)."""

    waypoint: tuple[float, float, float]
    stop: bool


@dataclass(frozen=True)
class MixedDecision:
    executed: Action
    expert_executed: bool
    label_valid: bool


class DaggerMixer:
    def __init__(self, alpha: float, seed: int | None = None):
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha must be within [0, 1], got {alpha}")
        self.alpha = float(alpha)
        self.rng = np.random.default_rng(seed)
        self.decisions = 0
        self.expert_decisions = 0

    def mix(self, policy: Action, expert: Action | None) -> MixedDecision:
        # One draw per decision, also when the label is missing, so the random stream (and the
        # choices of later decisions) does not depend on oracle timeouts.
        draw = self.rng.random()
        self.decisions += 1
        if expert is None:
            return MixedDecision(policy, expert_executed=False, label_valid=False)
        use_expert = draw < self.alpha
        self.expert_decisions += int(use_expert)
        return MixedDecision(expert if use_expert else policy, use_expert, label_valid=True)

    @property
    def expert_fraction(self) -> float:
        return self.expert_decisions / self.decisions if self.decisions else 0.0


def alpha_for_round(initial_alpha: float, round_index: int, decay: float = 1.0) -> float:
    """alpha of DAgger round r (0-based): the paper keeps alpha fixed (decay 1); VLN-CE decays
    the expert probability geometrically (beta = 0.75^r)."""
    return float(initial_alpha) * float(decay) ** int(round_index)
