"""`ros2 run difnav_policy evaluate`: the command line of evaluation.evaluate."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..evaluation import report
from ..evaluation.robot import RIGS
from ..evaluation.evaluate import (AGENTS, __doc__ as DESCRIPTION, agent_observation, check_node_params,
                                   evaluate)
from ..graph.params import LOW_LEVEL_MAX_STEPS


def parse_args(argv):
    from difnav_policy.resources import default_checkpoint_path

    parser = argparse.ArgumentParser(prog="ros2 run difnav_policy evaluate", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", choices=AGENTS, default="difnav",
                        help="difnav: the navigator with --checkpoint; oracle, random, forward: "
                             "the bounds (the baseline node, no checkpoint)")
    parser.add_argument("--checkpoint", type=Path, default=default_checkpoint_path())
    parser.add_argument("--width", type=int, default=None,
                        help="view width [px]: the checkpoint's for difnav, 64 for the bounds")
    parser.add_argument("--height", type=int, default=None,
                        help="view height [px]: the checkpoint's for difnav, 64 for the bounds")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="dataset directory or split file (default: the procedural default)")
    parser.add_argument("--split", default="val_seen")
    parser.add_argument("--per-category", type=int, default=None,
                        help="N episodes of each scene category, route-balanced (one instruction per route first)")
    parser.add_argument("--episodes", type=int, default=None, help="at most N episodes, route-balanced")
    parser.add_argument("--episode-ids", nargs="*", default=None)
    parser.add_argument("--out", type=Path, default=Path("out/evaluate"))
    parser.add_argument("--plots", type=int, default=6, help="top-down PNGs of the first N episodes")
    parser.add_argument("--num-samples", type=int, default=0,
                        help="diffusion samples per decision (default 0: the checkpoint's num_samples)")
    parser.add_argument("--max-steps", type=int, default=0,
                        help="decisions per episode before it ends (0: the simulator's, DifNav's 75; "
                             f"{LOW_LEVEL_MAX_STEPS} for a discrete-action checkpoint)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=600.0,
                        help="wall seconds per episode (default 600; with --robot at least three "
                             "times the episode's simulated-time budget); an episode past it is "
                             "listed under failures in summary.json, not scored")
    parser.add_argument("--robot", choices=sorted(RIGS), default=None, metavar="RIG",
                        help="drive the navigator as on a robot with this camera rig "
                             f"({', '.join(sorted(RIGS))}): robot-mode simulator, "
                             "panorama_assembler, asynchronous navigator and waypoint_follower, "
                             "each its own process, in simulated time")
    parser.add_argument("--param", action="append", default=[], metavar="NODE.NAME:=VALUE",
                        help="a parameter of one node of the stack, applied after its params "
                             "file (e.g. navigator.arrival_tolerance:=0.1); repeatable")
    return parser.parse_args(argv)


def parse_node_params(specs: list[str]) -> dict[str, dict]:
    """`NODE.NAME:=VALUE` strings -> {node: {name: value}}, VALUE read as YAML (as `ros2 run
    ... -p` reads it). A malformed one raises ValueError naming it."""
    import yaml

    params: dict[str, dict] = {}
    for spec in specs:
        key, sep, text = spec.partition(":=")
        node, dot, name = key.partition(".")
        if not sep or not dot or not node or not name:
            raise ValueError(f"--param {spec!r} is not NODE.NAME:=VALUE")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ValueError(f"--param {spec!r}: the value is not YAML ({error})") from None
        params.setdefault(node, {})[name] = value
    return params


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.agent == "difnav" and not args.checkpoint.exists():
        print(f"evaluate: checkpoint {args.checkpoint} does not exist", file=sys.stderr)
        return 2
    if args.robot is not None and args.agent != "difnav":
        print("evaluate: --robot evaluates the navigator (--agent difnav) only", file=sys.stderr)
        return 2
    try:
        agent_observation(args.agent, args.checkpoint, args.width, args.height)
        node_params = parse_node_params(args.param)
        check_node_params(node_params, args.agent, args.robot)
    except ValueError as error:
        print(f"evaluate: {error}", file=sys.stderr)
        return 2
    dataset = args.dataset
    if dataset is None:
        from difnav_sim.tasks.dataset import ensure_default_dataset
        dataset = Path(ensure_default_dataset())
    summary = evaluate(args.checkpoint, dataset, args.split, args.out, args.per_category,
                       args.episodes, args.episode_ids, args.plots, args.seed, args.num_samples,
                       args.max_steps, args.timeout, agent=args.agent, width=args.width,
                       height=args.height, robot=args.robot, node_params=node_params)
    print(report.markdown_table(summary))
    print(f"results in {args.out}/ (episodes.csv, summary.md, episode_*.png)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
