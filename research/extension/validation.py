"""`python -m research.extension.validation --checkpoint C --bags DIR... [--scene-dirs D...]`:
difnav_policy's grounding table for any research checkpoint."""

from __future__ import annotations

from difnav_policy.cli import validation as validation_cli

from .model import ResearchPolicy
from .scene_inputs import SceneInputs
from .train import add_scene_dirs


def main(argv=None) -> int:
    parser = validation_cli.build_parser(prog="python -m research.extension.validation")
    add_scene_dirs(parser)
    args = parser.parse_args(argv)
    return validation_cli.run(args, parser, policy_class=ResearchPolicy, prepare_records=SceneInputs(args.scene_dirs))


if __name__ == "__main__":
    raise SystemExit(main())
