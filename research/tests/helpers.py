"""Research versions of the package suites' tiny configs and policies."""

import torch

from research.extension import ResearchConfig, ResearchPolicy

from test_model import TINY
from test_train import small_config


def research_config(base=None, **changes) -> ResearchConfig:
    """A ResearchConfig of a product config's fields (default: the test_model TINY sizes) and changes."""
    fields = TINY if base is None else base.to_dict()
    return ResearchConfig.from_dict({**fields, **changes})


def tiny_research_policy(**overrides) -> ResearchPolicy:
    torch.manual_seed(0)
    return ResearchPolicy(research_config(**overrides))


def small_research_config(**changes) -> ResearchConfig:
    """test_train's small_config with research changes."""
    return research_config(small_config(), **changes)
