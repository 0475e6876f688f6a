"""`python -m research.extension.in_process eval|collect`: difnav_policy's in-process episodes
(difnav_policy.cli.in_process, the same flags) for any research checkpoint, with the diagnosis
controls' inputs (ResearchRollout) and the stop over decisions (ResearchAgent)."""

from __future__ import annotations

from difnav_policy.cli import in_process as in_process_cli

from .agent import ResearchAgent
from .model import ResearchPolicy
from .rollout import ResearchRollout


def main(argv=None) -> int:
    return in_process_cli.main(argv, prog="python -m research.extension.in_process", policy_class=ResearchPolicy,
                               agent_class=ResearchAgent, rollout_class=ResearchRollout)


if __name__ == "__main__":
    raise SystemExit(main())
