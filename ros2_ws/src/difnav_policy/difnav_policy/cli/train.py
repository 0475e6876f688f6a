"""`ros2 run difnav_policy train --bags DIR --out CKPT.pt`: the command line of training.train."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Sequence

from ..data.robot_bags import RobotBagError, RobotBagOptions
from ..model.policy import DifNavPolicy
from ..training.config import TRAINABLE_MODULES, TrainConfig, add_train_arguments, train_config_from_args
from ..training.train import log, parse_config_changes, train


def build_parser(prog: str = "train") -> argparse.ArgumentParser:
    """The run's inputs and outputs here; the training settings are TrainConfig's flags
    (training.config.add_train_arguments), with TrainConfig's defaults and --epochs | --steps
    required. A caller may add arguments before parse_args."""
    p = argparse.ArgumentParser(prog=prog, description="Train the DifNav policy from episode bags.")
    p.add_argument("--bags", nargs="+", required=True, help="bag directories (searched recursively)")
    p.add_argument("--out", required=True, help="checkpoint to write (.pt)")
    p.add_argument("--config", default=None, help="cpu | paper | path.json (default cpu)")
    p.add_argument("--init", default=None, help="checkpoint to fine-tune (keeps its action stats)")
    p.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE",
                   help="with --init: change these config fields of the init checkpoint and keep "
                        "every weight that still fits (e.g. episode_progress=false)")
    p.add_argument("--fresh", nargs="+", default=[], metavar="MODULE", choices=TRAINABLE_MODULES,
                   help="with --init: these modules start from random weights (e.g. action_head, "
                        "to train a new head on the checkpoint's state encoder)")
    p.add_argument("--resume", action="store_true", help="continue from --out")
    p.add_argument("--val-bags", nargs="+", default=None,
                   help="held-out bag directories (e.g. val_seen expert demonstrations) measured "
                        "during training; learning curves in <out stem>.curves.png")
    robot = p.add_argument_group(
        "robot bags", "bags of a robot's standard topics (camera Images + CameraInfo, odometry, "
        "the instruction on /instruction or in the bag directory's instruction.txt, which wins), "
        "read next to episode bags; see difnav_policy.data.robot_bags")
    robot.add_argument("--robot-rig", default=None, metavar="PARAMS.yaml",
                       help="panorama_assembler params file of the robot's cameras (e.g. "
                            "config/panorama_four_cameras.yaml); a bag's own rig.yaml wins")
    robot.add_argument("--robot-spacing", type=float, default=None, metavar="M",
                       help="decision points every M metres along the recorded path, labelled "
                            "with the pose M ahead (default: the policy's waypoint_spacing)")
    robot.add_argument("--robot-odom", default=None, metavar="TOPIC",
                       help="odometry topic (default /odom, or the bag's only Odometry topic)")
    robot.add_argument("--robot-instruction-topic", default="/instruction", metavar="TOPIC",
                       help="std_msgs/String topic of the instruction (default /instruction)")
    add_train_arguments(p, TrainConfig())
    return p


def parse_args(argv: Sequence[str] | None, p: argparse.ArgumentParser | None = None) -> argparse.Namespace:
    """The parsed and checked arguments (p: build_parser's parser, default a new one)."""
    p = build_parser() if p is None else p
    args = p.parse_args(argv)
    try:
        args.train_config = train_config_from_args(args)
        args.init_changes = parse_config_changes(args.set)
    except ValueError as error:
        p.error(str(error))
    if args.init_changes and not args.init:
        p.error("--set changes the --init checkpoint's config: give --init")
    if args.fresh and not args.init:
        p.error("--fresh re-initialises modules of the --init checkpoint: give --init")
    if args.robot_spacing is not None and not args.robot_spacing > 0:
        p.error(f"--robot-spacing must be > 0 m, got {args.robot_spacing}")
    if args.robot_rig is not None and not Path(args.robot_rig).is_file():
        p.error(f"--robot-rig {args.robot_rig}: no such file (a panorama_assembler params file, "
                "e.g. config/panorama_four_cameras.yaml)")
    args.robot_bags = RobotBagOptions(rig=args.robot_rig, spacing=args.robot_spacing,
                                      odom_topic=args.robot_odom,
                                      instruction_topic=args.robot_instruction_topic)
    return args


def run(args: argparse.Namespace, policy_class: type = DifNavPolicy, prepare_records=None) -> int:
    """Train as parse_args' arguments say; policy_class and prepare_records go to train()."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.config is not None and (args.init or (args.resume and Path(args.out).exists())):
        log.warning("--config is ignored with --init/--resume: the checkpoint's config is used")
    try:
        train(args.config, args.bags, args.out, args.train_config, init=args.init,
              init_changes=args.init_changes, init_fresh=tuple(args.fresh), resume=args.resume,
              val_bags=args.val_bags, policy_class=policy_class, prepare_records=prepare_records,
              robot_bags=getattr(args, "robot_bags", None))
    except RobotBagError as error:  # user input: the message names the fix, no traceback
        log.error("%s", error)
        return 2
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run(parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
