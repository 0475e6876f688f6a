"""Training of research policies: difnav_policy's train with ResearchPolicy and the scenes'
inputs. The command line is the product's (`ros2 run difnav_policy train`'s flags; --set takes
ResearchConfig's fields too) plus --scene-dirs:

    python -m research.extension.train --bags DIR --out CKPT.pt --init R1.pt \
        --set goal_head_kind=landmark_pointer --fresh goal_head --train-only goal_head \
        --scene-dirs data/big --steps 3000
"""

from __future__ import annotations

from typing import Sequence

from difnav_policy.cli import train as train_cli
from difnav_policy.data.training_data import load_training_data
from difnav_policy.training.train import train as product_train

from .model import ResearchPolicy
from .scene_inputs import SceneInputs


def train(config, bag_dirs, out, train_config=None, *, scene_dirs: Sequence[str] = (), **kwargs):
    """difnav_policy.training.train.train as ResearchPolicy, with the inputs of scene_dirs."""
    return product_train(config, bag_dirs, out, train_config, policy_class=ResearchPolicy,
                         prepare_records=SceneInputs(scene_dirs), **kwargs)


def load_research_training_data(policy, bag_dirs, cache_dir=None, scene_dirs: Sequence[str] = (), **kwargs):
    """difnav_policy.data.training_data.load_training_data with the scene inputs the policy reads."""
    return load_training_data(policy, bag_dirs, cache_dir, prepare_records=SceneInputs(scene_dirs), **kwargs)


def add_scene_dirs(parser) -> None:
    parser.add_argument("--scene-dirs", nargs="+", default=(), metavar="DATASET",
                        help="the dataset folders the bags were recorded in, for a policy that reads the "
                             "scenes (a landmark pointer, the landmark or stated-goal control)")


def main(argv=None) -> int:
    parser = train_cli.build_parser(prog="python -m research.extension.train")
    add_scene_dirs(parser)
    args = train_cli.parse_args(argv, parser)
    return train_cli.run(args, policy_class=ResearchPolicy, prepare_records=SceneInputs(args.scene_dirs))


if __name__ == "__main__":
    raise SystemExit(main())
