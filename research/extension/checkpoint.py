"""Checkpoints as ResearchPolicy: every checkpoint the product loads, and those that use a
research lever or diagnosis control (which the product's loader refuses)."""

from __future__ import annotations

from difnav_policy.checkpoint import load_checkpoint, read_checkpoint_config

from .config import ResearchConfig
from .model import ResearchPolicy


def load_research_checkpoint(path, map_location="cpu"):
    """(ResearchPolicy, extra) of a checkpoint file (difnav_policy.checkpoint.load_checkpoint)."""
    return load_checkpoint(path, map_location, policy_class=ResearchPolicy)


def read_research_config(path) -> ResearchConfig:
    """A checkpoint's config as a ResearchConfig, without building the policy."""
    return read_checkpoint_config(path, ResearchConfig)
