"""The research extension of the DifNav policy: the experiment-only levers and the diagnosis
controls (privileged inputs), as subclasses of the product's config, modules, agent and in-process
rollout. difnav_policy has no branch for any of them; its checkpoint loader refuses a checkpoint
that uses one, and load_research_checkpoint loads every checkpoint.

    from research.extension import ResearchAgent, load_research_checkpoint
    policy, _ = load_research_checkpoint("runs/s13/pg1.pt")
    agent = ResearchAgent(policy)
    agent.reset(instruction, goal=goal_xyz)
"""

from .agent import ResearchAgent
from .checkpoint import load_research_checkpoint, read_research_config
from .config import RESEARCH_FIELDS, ResearchConfig, research_defaults
from .model import ResearchPolicy
from .rollout import ResearchRollout

__all__ = ["RESEARCH_FIELDS", "ResearchAgent", "ResearchConfig", "ResearchPolicy", "ResearchRollout",
           "load_research_checkpoint", "read_research_config", "research_defaults"]
