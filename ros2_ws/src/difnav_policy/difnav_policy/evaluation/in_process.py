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
import time
from dataclasses import dataclass, field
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
    trace: bool = False  # keep every decision's stop signals and true distance (stop-rule replays)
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

    def start_agent(self, episode, seed: int) -> None:
        """Start the agent's episode (a subclass may give the agent more of the episode)."""
        self.agent.reset(episode.instruction, seed=seed)

    def agent_decision(self, frame, pose):
        """The agent's Decision on this observation."""
        return self.agent.decide(frame.rgb, frame.depth, frame.headings, pose)

    def run(self, episode_id: str) -> EpisodeOutcome:
        env, opts = self.env, self.options
        began = time.perf_counter()
        observation = env.reset(episode_id)
        episode = env.episode
        if self.agent is not None:
            # one sampler seed per episode: an episode's decisions do not depend on the episodes
            # before it (subsets reproduce, and a stop-rule replay matches a normal run)
            self.start_agent(episode, episode_seed(opts.seed, episode.instruction))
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
                decision = self.agent_decision(frame, pose)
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
