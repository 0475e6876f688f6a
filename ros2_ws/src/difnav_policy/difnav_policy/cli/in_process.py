"""`python -m difnav_policy.cli.in_process eval|collect`: episodes without a ROS graph
(evaluation.in_process): evaluate a checkpoint, or record episode bags (the expert's
demonstrations, DART recovery data, a policy's DAgger rollouts)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

import numpy as np
from tqdm import tqdm

from difnav_common.observation import ObservationSpec
from difnav_sim.tasks.env import VLNCEEnv

from ..agent import NavigatorAgent
from ..checkpoint import CheckpointError, load_checkpoint
from ..episodes import select_episodes
from ..evaluation import report
from ..evaluation.evaluate import plot_runs
from ..evaluation.in_process import InProcessRollout, RolloutOptions, _row, stop_trace, write_bag
from ..graph.runner import EpisodeRun
from ..model.policy import DifNavPolicy
from ..resources import default_checkpoint_path


def main(argv=None, *, prog: str = "python -m difnav_policy.cli.in_process", policy_class: type = DifNavPolicy,
         agent_class: type = NavigatorAgent, rollout_class: type = InProcessRollout) -> int:
    """`python -m difnav_policy.cli.in_process eval|collect`: see the module docstring.
    policy_class, agent_class and rollout_class: what loads and runs the checkpoint (the research
    tools pass their subclasses)."""
    parser = argparse.ArgumentParser(prog=prog)
    parser.add_argument("command", choices=("eval", "collect"))
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="policy checkpoint (eval: default the bundled one; collect: none = expert only)")
    parser.add_argument("--dataset", type=Path,
                        default=Path(os.environ.get("DIFNAV_DATA_DIR", "data")) / "default")
    parser.add_argument("--split", default="val_seen")
    parser.add_argument("--per-category", type=int, default=None)
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--skip", type=int, default=0, help="leave out the first N (route-balanced) episodes")
    parser.add_argument("--resume", action="store_true",
                        help="collect: keep the episode bags already complete under --out (an interrupted "
                             "collection) and run only the others")
    parser.add_argument("--episode-ids", type=Path, default=None,
                        help="file of the episode ids to run, one per line (a held-out part of train)")
    parser.add_argument("--alpha", type=float, default=None, help="expert probability (eval 0, collect 1)")
    parser.add_argument("--dart-noise-deg", type=float, default=0.0)
    parser.add_argument("--oracle-stop", action="store_true")
    parser.add_argument("--never-stop", action="store_true")
    parser.add_argument("--trace", action="store_true",
                        help="eval: write stop_traces.json, every decision's stop signals and true distance "
                             "(with --never-stop, the input of the stop-rule replays in research/)")
    parser.add_argument("--stop-threshold", type=float, default=None,
                        help="replace the checkpoint's stop_threshold (normalised predicted distance; "
                             "tune it on a held-out part of train, never on val_seen)")
    parser.add_argument("--max-steps", type=int, default=None,
                        help="decisions per episode (default: the simulator's 75, DifNav's limit)")
    parser.add_argument("--num-samples", type=int, default=None,
                        help="diffusion samples per decision (default: the checkpoint's num_samples)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--width", type=int, default=None, help="view size (default: the checkpoint's)")
    parser.add_argument("--plots", type=int, default=6, help="eval: top-down PNGs of the first N episodes")
    parser.add_argument("--out", type=Path, default=Path("out/in_process"))
    args = parser.parse_args(argv)

    checkpoint = args.checkpoint
    if checkpoint is None and args.command == "eval":
        checkpoint = default_checkpoint_path()
    agent, spec = None, ObservationSpec(height=args.width or 64, width=args.width or 64)
    if checkpoint is not None:
        try:
            policy, _ = load_checkpoint(checkpoint, policy_class=policy_class)
        except CheckpointError as error:
            parser.error(str(error))
        if args.stop_threshold is not None:
            try:
                policy.set_stop_threshold(args.stop_threshold)
            except ValueError as error:
                parser.error(f"--stop-threshold: {error}")
        agent = agent_class(policy, num_samples=args.num_samples, seed=args.seed)
        # the checkpoint's observation, as the ROS evaluation renders it; --width: square views
        spec = agent.observation if not args.width else agent.observation.replace(
            height=args.width, width=args.width)
    alpha = args.alpha if args.alpha is not None else (0.0 if args.command == "eval" else 1.0)
    options = RolloutOptions(alpha=alpha, dart_noise_deg=args.dart_noise_deg, oracle_stop=args.oracle_stop,
                             never_stop=args.never_stop, record=args.command == "collect", seed=args.seed,
                             trace=args.trace,
                             oracle_radius=agent.config.waypoint_spacing if agent else 0.5)
    if args.max_steps is not None and args.max_steps < 1:
        parser.error(f"--max-steps must be >= 1, got {args.max_steps}")
    wanted = None
    if args.episode_ids is not None:
        try:
            wanted = [line.strip() for line in args.episode_ids.read_text().splitlines() if line.strip()]
        except OSError as error:
            parser.error(f"--episode-ids: {error}")
        if not wanted:
            parser.error(f"--episode-ids: {args.episode_ids} lists no episode")
    try:
        r2r, episodes = select_episodes(args.dataset, args.split, args.per_category, None, wanted)
    except KeyError as error:
        parser.error(f"--episode-ids: {error.args[0]}")
    if args.resume and args.command != "collect":
        parser.error("--resume is for collect (an interrupted collection of episode bags)")
    episodes = episodes[args.skip:]
    if args.episodes:
        episodes = episodes[:args.episodes]
    env = VLNCEEnv(args.dataset, split=args.split, width=spec.width, height=spec.height,
                   num_views=spec.num_views, hfov=spec.hfov, max_depth=spec.max_depth,
                   max_steps=args.max_steps, seed=args.seed)
    rollout = rollout_class(env, agent, options)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.resume:
        # rosbag2 writes metadata.yaml when a bag closes: a bag without it was cut off and runs again
        kept = {e.episode_id for e in episodes if (args.out / f"episode_{e.episode_id}" / "metadata.yaml").exists()}
        episodes = [e for e in episodes if e.episode_id not in kept]
        for e in episodes:
            shutil.rmtree(args.out / f"episode_{e.episode_id}", ignore_errors=True)
        print(f"--resume: {len(kept)} complete episode bags kept, {len(episodes)} to collect")
    rows, runs, traces = [], [], []
    for episode in tqdm(episodes, desc=f"{args.command} {args.split}", unit="episode"):
        outcome = rollout.run(episode.episode_id)
        rows.append(_row(outcome, episode))
        if args.trace:
            traces.append(stop_trace(outcome, episode))
        if args.command == "eval" and len(runs) < args.plots:
            runs.append(EpisodeRun(
                episode_id=str(episode.episode_id), scene_id=episode.scene_id,
                scene_category=episode.scene_category, instruction=episode.instruction,
                goal=np.asarray(episode.goal_position), reference_path=np.asarray(episode.reference_path),
                result=outcome.result, trajectory=np.asarray(outcome.result["trajectory"]),
                samples=outcome.samples, wall_time_s=outcome.wall_time_s,
                trajectory_id=str(episode.trajectory_id)))
        if args.command == "collect":
            write_bag(outcome, args.out)
    summary = report.summarise(rows)
    if args.command == "eval":
        report.write_results(args.out, rows, summary, {"checkpoint": str(checkpoint), "split": args.split,
                                                       "options": options.__dict__})
        plot_runs(runs, r2r, args.out)
        if args.trace:
            (args.out / "stop_traces.json").write_text(json.dumps(
                {"checkpoint": str(checkpoint), "split": args.split, "options": options.__dict__,
                 "episodes": traces}))
    else:
        (args.out / "collect_summary.json").write_text(json.dumps({"summary": summary,
                                                                   "options": options.__dict__}, indent=1))
    print(report.markdown_table(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
