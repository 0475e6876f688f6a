"""Episodes without a ROS graph: the simulator core (VLNCEEnv), the navigator core
(NavigatorAgent), the geodesic expert and the DAgger mixing rule in one process.

The ROS graph (evaluate, dagger collect) is the contract a robot sees; this loop runs the same
cores with the same semantics (one decision per panorama, the executed waypoint as the goal, a
stop ends the episode) without DDS and process start-up, so experiments that need hundreds of
episodes (diagnosis rows, recovery data, many DAgger rollouts) fit in CPU minutes. Episodes it
records are ordinary episode bags for `train`.

Extra knobs for experiments, none of which the ROS graph has:
- dart_noise_deg: DART-style recovery data. When the expert's waypoint is executed, it is
  turned by a Gaussian angle first; the recorded label stays the expert's clean answer.
- oracle_stop: the learned motion with the expert's stop (diagnosis).
- never_stop: the policy's stops are ignored until max_steps (diagnosis: OSR at 75 decisions).
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..agent import episode_seed
from ..dagger.mixing import Action, DaggerMixer
from ..data.records import DecisionRecord, EpisodeRecord


@dataclass
class RolloutOptions:
    alpha: float = 0.0  # probability that the expert's action is executed (1: demonstrations)
    oracle_radius: float = 0.5  # waypoint radius asked of the expert [m]
    dart_noise_deg: float = 0.0  # std of the angle added to executed expert waypoints
    oracle_stop: bool = False  # stop exactly when the expert says stop
    never_stop: bool = False  # ignore the policy's stop decisions
    record: bool = False  # keep images and labels for an episode bag
    trace: bool = False  # keep every decision's stop signals and true distance (stop_rules.py)
    seed: int = 0


@dataclass
class EpisodeOutcome:
    result: dict
    record: EpisodeRecord | None
    samples: list = field(default_factory=list)
    trace: list = field(default_factory=list)  # per decision, with RolloutOptions.trace
    decisions: int = 0
    wall_time_s: float = 0.0


def _rotate_about(origin, point, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = point[0] - origin[0], point[1] - origin[1]
    return np.array([origin[0] + c * dx - s * dy, origin[1] + s * dx + c * dy, point[2]])


class InProcessRollout:
    """Runs episodes of one VLNCEEnv with an agent (None: the expert alone)."""

    def __init__(self, env, agent=None, options: RolloutOptions | None = None):
        self.env = env
        self.agent = agent
        self.options = options or RolloutOptions()
        if self.agent is None and self.options.alpha < 1.0:
            raise ValueError("without an agent only the expert can act: alpha must be 1")
        self.mixer = DaggerMixer(self.options.alpha, seed=self.options.seed)
        self.rng = np.random.default_rng(self.options.seed + 1)
        self._visibility = None  # (scene id, LandmarkVisibility) of the last episode's scene

    def _landmark_sight(self, episode):
        """The named landmark's sight for a perfect-detector control only (None otherwise)."""
        if self.agent.config.privileged_goal_point != "landmark_in_sight":  # implies privileged_goal
            return None
        from difnav_sim.tasks.landmarks import LandmarkVisibility

        from ..data.landmarks import LandmarkSight

        scene = self.env.scene
        if scene is None or scene.annotations is None:
            raise ValueError(f"episode {episode.episode_id}: its scene has no annotations, so the "
                             "perfect-landmark-detector control cannot run it")
        if self._visibility is None or self._visibility[0] != episode.scene_id:
            self._visibility = (episode.scene_id, LandmarkVisibility(scene.mesh))
        return LandmarkSight(scene, episode.goal_position, self._visibility[1])

    def _stated_goal(self, episode):
        """The point the episode's instruction names, for a stated-goal control only (None otherwise)."""
        if self.agent.config.privileged_goal_point != "stated":
            return None
        from difnav_sim.tasks.landmarks import stated_goal

        scene = self.env.scene
        point = stated_goal(None if scene is None else scene.annotations, episode.goal_position)
        if point is None:
            raise ValueError(f"episode {episode.episode_id}: its instruction names no annotated place, "
                             "so the stated-goal control cannot run it")
        return point

    def run(self, episode_id: str) -> EpisodeOutcome:
        env, opts = self.env, self.options
        began = time.perf_counter()
        observation = env.reset(episode_id)
        episode = env.episode
        sight = None
        if self.agent is not None:
            # one sampler seed per episode: an episode's decisions do not depend on the episodes
            # before it (subsets reproduce, and a stop-rule replay matches a normal run)
            self.agent.reset(episode.instruction, goal=np.asarray(episode.goal_position, dtype=np.float64),
                             seed=episode_seed(opts.seed, episode.instruction),
                             stated_goal=self._stated_goal(episode))
            sight = self._landmark_sight(episode)
        record = EpisodeRecord(
            episode_id=str(episode.episode_id), scene_id=episode.scene_id,
            trajectory_id=str(episode.trajectory_id), scene_category=episode.scene_category,
            split=env.split, instruction=episode.instruction,
            start_pose=tuple(float(v) for v in observation.pose), goal=np.asarray(episode.goal_position),
            success_radius=float(episode.success_radius), geodesic_distance=float(episode.geodesic_distance),
            reference_path=np.asarray(episode.reference_path), max_steps=int(env.max_steps),
        ) if opts.record else None
        samples, trace, step = [], [], 0
        while not env.done:
            frame, pose = observation.frame, observation.pose
            try:
                answer = env.oracle(pose, opts.oracle_radius)
                expert = Action(tuple(float(v) for v in answer.waypoint), bool(answer.stop))
            except ValueError:
                answer, expert = None, None
            policy, heading, decision = expert, math.nan, None
            if self.agent is not None:
                decision = self.agent.decide(frame.rgb, frame.depth, frame.headings, pose,
                                             landmark=None if sight is None else sight.row(pose))
                stop = decision.stop
                if opts.never_stop:
                    stop = False
                if opts.oracle_stop and expert is not None:
                    stop = expert.stop
                policy = Action(tuple(float(v) for v in decision.waypoint_world), bool(stop))
                samples.append(decision.samples_world)
                heading = decision.heading_world
                if opts.trace:
                    trace.append({"step": step, "distance_to_goal_m": float(env.distance_to_goal(pose[:3])),
                                  "stop_score": decision.predicted_distance,
                                  "predicted_distance_m": decision.predicted_distance_m,
                                  "goal_distance_m": decision.goal_distance_m,
                                  "path_distance_m": float(self.agent.path_distance),
                                  "policy_stop": bool(decision.stop),
                                  "expert_stop": bool(expert.stop) if expert else False})
            if policy is None:
                raise RuntimeError(f"episode {episode.episode_id}: the expert has no answer at {pose}")
            mixed = self.mixer.mix(policy, expert)
            executed = mixed.executed
            goal = np.asarray(executed.waypoint, dtype=np.float64)
            if mixed.expert_executed:
                heading = math.nan
                if opts.dart_noise_deg > 0 and not executed.stop:
                    goal = _rotate_about(pose, goal, math.radians(self.rng.normal(0.0, opts.dart_noise_deg)))
            if record is not None:
                record.decisions.append(DecisionRecord(
                    step=step, rgb=frame.rgb, depth=frame.depth, headings=frame.headings,
                    pose=tuple(float(v) for v in pose), label_valid=mixed.label_valid,
                    expert_waypoint=np.asarray(expert.waypoint if expert else pose[:3], dtype=np.float64),
                    expert_stop=bool(expert.stop) if expert else False,
                    expert_geodesic_distance=float(answer.geodesic_distance) if answer else math.nan,
                    expert_executed=mixed.expert_executed, executed_waypoint=goal,
                    executed_stop=executed.stop, policy_waypoint=np.asarray(policy.waypoint),
                    policy_stop=policy.stop,
                    policy_predicted_distance=decision.predicted_distance if decision else math.nan,
                    hfov=float(frame.hfov), max_depth=float(frame.max_depth)))
            step += 1
            if executed.stop:
                env.stop()
                break
            observation = env.step(goal, None if math.isnan(heading) else heading).observation
        result = env.last_result.to_dict()
        result["trajectory"] = np.asarray(env.trajectory).tolist()
        if record is not None:
            record.result = dict(result)
            record.complete = True
        return EpisodeOutcome(result, record, samples, trace, step, time.perf_counter() - began)


def write_bag(outcome: EpisodeOutcome, out_dir: Path, storage: str = "mcap",
              compression: str | None = None, compression_level: int | None = None) -> Path:
    """The outcome's record as an episode bag under out_dir (episode_<id>). compression /
    compression_level: as data.bags.EpisodeBagWriter's (None: its default, zstd chunks)."""
    from ..data.bags import DEFAULT_COMPRESSION, write_episode_record

    if outcome.record is None:
        raise ValueError("the rollout was run without record=True")
    path = Path(out_dir) / f"episode_{outcome.record.episode_id}"
    return write_episode_record(path, outcome.record, storage=storage,
                                compression=compression or DEFAULT_COMPRESSION,
                                compression_level=compression_level)


def _row(outcome: EpisodeOutcome, episode) -> dict:
    row = {"episode_id": str(episode.episode_id), "trajectory_id": str(episode.trajectory_id),
           "scene_id": episode.scene_id, "scene_category": episode.scene_category or "user",
           "instruction": episode.instruction, "wall_time_s": round(outcome.wall_time_s, 3)}
    row.update({k: v for k, v in outcome.result.items() if k != "trajectory"})
    return row


def stop_trace(outcome: EpisodeOutcome, episode) -> dict:
    """One episode's decisions for stop-rule replay: where the episode ends when no rule fires."""
    return {"episode_id": str(episode.episode_id), "trajectory_id": str(episode.trajectory_id),
            "scene_category": episode.scene_category or "user",
            "success_radius_m": float(episode.success_radius),
            "end_reason": outcome.result["end_reason"],
            "final_distance_m": float(outcome.result["navigation_error"]), "decisions": outcome.trace}


def main(argv=None) -> int:
    """`python -m difnav_policy.evaluation.in_process eval|collect`: see the module docstring."""
    import argparse
    import json
    import os

    from tqdm import tqdm

    from difnav_sim.observation import ObservationSpec
    from difnav_sim.tasks.env import VLNCEEnv

    from ..agent import NavigatorAgent
    from ..checkpoint import load_checkpoint
    from ..episodes import select_episodes
    from ..graph.runner import EpisodeRun
    from ..resources import default_checkpoint_path
    from . import report
    from .evaluate import plot_runs

    parser = argparse.ArgumentParser(prog="python -m difnav_policy.evaluation.in_process")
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
                             "(with --never-stop, the input of evaluation.stop_rules)")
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
        policy, _ = load_checkpoint(checkpoint)
        if args.stop_threshold is not None:
            if policy.config.stop_signal != "distance_head":
                parser.error(f"--stop-threshold sets the distance head's threshold; this checkpoint stops on "
                             f"its goal head (stop_signal '{policy.config.stop_signal}', goal_stop_m "
                             f"{policy.config.goal_stop_m})")
            if policy.config.stop_mode != "distance" or not 0.0 < args.stop_threshold < 1.0:
                parser.error("--stop-threshold needs a checkpoint with stop_mode 'distance' and a value "
                             f"in (0, 1), got {args.stop_threshold} for stop_mode '{policy.config.stop_mode}'")
            policy.config = replace(policy.config, stop_threshold=args.stop_threshold)
            policy.distance_head.threshold = args.stop_threshold
        agent = NavigatorAgent(policy, num_samples=args.num_samples, seed=args.seed)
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
    rollout = InProcessRollout(env, agent, options)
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
