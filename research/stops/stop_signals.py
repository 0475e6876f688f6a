"""Per-decision stop signals of checkpoints on recorded episode bags, teacher-forced, without
rendering: the stop_traces.json format of `in_process eval --trace`, so stop_rules replays and
stop_hazard fits rules on thousands of recorded rollouts instead of a few traced ones.

The distance head and the goal head are deterministic functions of the observation (only the
waypoint is sampled), so on a bag the policy recorded itself, a never-stop rollout of the same
checkpoint, the signals are the ones it computed online (checked against the bag's
policy_predicted_distance, which holds the stop score). On anyone else's bag they are what the checkpoint would have said in
those states. The true distance of a decision is the expert's geodesic distance.

`python -m research.stops.stop_signals --bags DIR [DIR ...] --checkpoints A.pt [B.pt ...]
--out OUT` writes OUT/<checkpoint stem>.json per checkpoint (one feature pass serves them all).

`--landmark-control DATASET [...]` is a privileged control for a stop on the named landmark: the
goal head's distance is replaced by the true one (research.landmarks.targets: the instruction's named
object or doorway where it is in line of sight, 10 m where it is not or where the instruction
names only a room), so stop_rules' goal_head_m rules give what a perfect landmark detector
would. The datasets are those the bags were recorded in.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from tqdm import tqdm

from difnav_policy.data.features import PackedSamples, encoder_config_hash
from difnav_policy.data.training_data import TrainingData, load_training_data
from difnav_policy.history import GOAL_SCALE_M

from ..extension.checkpoint import load_research_checkpoint
from ..landmarks.targets import LANDMARK_KEY, attach_landmarks

log = logging.getLogger(__name__)


@torch.no_grad()
def decision_signals(policy, packed: PackedSamples, batch_size: int = 256,
                     progress: bool = True) -> dict[str, np.ndarray]:
    """stop_score, predicted_distance_m, goal_distance_m and policy_stop of every packed sample."""
    policy.eval()
    out: dict[str, list[np.ndarray]] = {"stop_score": [], "predicted_distance_m": [],
                                        "goal_distance_m": [], "policy_stop": []}
    starts = range(0, len(packed), batch_size)
    for start in tqdm(starts, desc="stop signals", unit="batch", disable=not progress):
        batch = packed.batch(torch.arange(start, min(start + batch_size, len(packed))))
        encoded = policy.state_encoder.encode(policy._to_device(batch))
        decision = policy.stop_decision(batch, encoded)
        metres, score, stop, goal = (decision[k] for k in ("predicted_distance", "stop_score", "stop",
                                                           "goal_distance"))
        out["stop_score"].append(score.cpu().numpy())
        out["predicted_distance_m"].append(metres.cpu().numpy())
        out["goal_distance_m"].append(np.full(len(score), np.nan) if goal is None else goal.cpu().numpy())
        out["policy_stop"].append(stop.cpu().numpy())
    return {k: np.concatenate(v) for k, v in out.items()}


def true_landmark_distances(data: TrainingData, dataset_dirs: Sequence[str]) -> np.ndarray:
    """[samples] the true distance [m] of the instruction's landmark where it is in sight, else
    GOAL_SCALE_M (what a landmark goal head reports for "not in sight")."""
    attach_landmarks(data.records, dataset_dirs)
    rows = np.stack([data.records[s.episode].inputs[LANDMARK_KEY][s.decision] for s in data.samples])
    return np.where(rows[:, 3] > 0.5, rows[:, 2] * GOAL_SCALE_M, GOAL_SCALE_M)


def swap_instructions(packed: PackedSamples, shift: int = 1) -> None:
    """Give every episode the instruction of the episode `shift` places on (in place): a stop
    that reads the instruction loses its separation, one that reads progress or the panorama
    alone keeps it."""
    if len(packed.instr_tokens) < 2:
        raise ValueError("swapping instructions needs at least two episodes")
    packed.instr_tokens = torch.roll(packed.instr_tokens, shift, dims=0)
    packed.instr_mask = torch.roll(packed.instr_mask, shift, dims=0)


def episodes_of(data: TrainingData, signals: dict[str, np.ndarray]) -> list[dict]:
    """The traces' episode dicts: every labelled decision of every bag, in order."""
    by_episode: dict[int, list[int]] = {}
    for i, sample in enumerate(data.samples):
        by_episode.setdefault(sample.episode, []).append(i)
    episodes = []
    for e, rows in by_episode.items():
        record = data.records[e]
        decisions = []
        for i in rows:
            sample = data.samples[i]
            decisions.append({
                "step": int(record.decisions[sample.decision].step),
                "distance_to_goal_m": float(sample.distance),
                "stop_score": float(signals["stop_score"][i]),
                "predicted_distance_m": float(signals["predicted_distance_m"][i]),
                "goal_distance_m": float(signals["goal_distance_m"][i]),
                "path_distance_m": float(sample.path_distance),
                "policy_stop": bool(signals["policy_stop"][i]),
                "expert_stop": bool(sample.stop),
                "recorded_stop_score": float(record.decisions[sample.decision].policy_predicted_distance),
            })
        result = record.result or {}
        final = result.get("navigation_error", decisions[-1]["distance_to_goal_m"])
        episodes.append({"episode_id": str(record.episode_id), "trajectory_id": str(record.trajectory_id),
                         "scene_category": record.scene_category, "success_radius_m": float(record.success_radius),
                         "end_reason": result.get("end_reason", "bag"), "final_distance_m": float(final),
                         "bag": str(data.bags[e]), "decisions": decisions})
    return episodes


def recorded_agreement(episodes: list[dict]) -> float | None:
    """Largest |teacher-forced - recorded| stop score over decisions where both are finite: about 0
    when the bags are the checkpoint's own rollouts. None when nothing compares."""
    gaps = [abs(d["stop_score"] - d["recorded_stop_score"]) for e in episodes for d in e["decisions"]
            if math.isfinite(d["stop_score"]) and math.isfinite(d["recorded_stop_score"])]
    return max(gaps) if gaps else None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m research.stops.stop_signals",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--bags", nargs="+", required=True, help="directories of episode bags")
    parser.add_argument("--checkpoints", nargs="+", required=True, type=Path)
    parser.add_argument("--out", type=Path, required=True, help="directory for <checkpoint stem>.json")
    parser.add_argument("--cache-dir", default=None, help="feature cache (default: the training cache)")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--num-threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--swap-instructions", action="store_true",
                        help="give every episode another episode's instruction (does the stop read it?)")
    parser.add_argument("--landmark-control", nargs="+", default=None, metavar="DATASET",
                        help="privileged control: the goal head's distance replaced by the true landmark's "
                             "(the datasets the bags were recorded in)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    if args.batch_size < 1:
        parser.error(f"--batch-size must be >= 1, got {args.batch_size}")
    if args.num_threads > 0:
        torch.set_num_threads(args.num_threads)
    stems = [p.stem for p in args.checkpoints]
    if len(set(stems)) != len(stems):
        parser.error(f"the checkpoints' file names must differ (outputs are named by them): {stems}")
    try:
        policies = [load_research_checkpoint(p)[0] for p in args.checkpoints]
    except Exception as error:  # a CheckpointError or an unreadable file: say which, stop
        parser.error(str(error))
    hashes = {encoder_config_hash(p.config) for p in policies}
    if len(hashes) != 1:
        parser.error("the checkpoints read different frozen features (encoder settings differ); "
                     "run them separately")
    try:
        data = load_training_data(policies[0], args.bags, cache_dir=args.cache_dir)
    except ValueError as error:
        parser.error(str(error))
    packed = PackedSamples(data.dataset)
    if args.swap_instructions:
        try:
            swap_instructions(packed)
        except ValueError as error:
            parser.error(str(error))
    true_landmark = None
    if args.landmark_control:
        try:
            true_landmark = true_landmark_distances(data, args.landmark_control)
        except (OSError, ValueError) as error:
            parser.error(str(error))
    args.out.mkdir(parents=True, exist_ok=True)
    for path, policy in zip(args.checkpoints, policies):
        signals = decision_signals(policy, packed, args.batch_size, progress=not args.no_progress)
        if true_landmark is not None:
            signals["goal_distance_m"] = true_landmark
        episodes = episodes_of(data, signals)
        target = args.out / f"{path.stem}.json"
        target.write_text(json.dumps({"checkpoint": str(path), "split": "bags",
                                      "options": {"bags": [str(b) for b in args.bags], "teacher_forced": True,
                                                  "swapped_instructions": bool(args.swap_instructions),
                                                  "landmark_control": args.landmark_control},
                                      "episodes": episodes}))
        gap = recorded_agreement(episodes)
        print(f"{path}: {len(episodes)} episodes, {sum(len(e['decisions']) for e in episodes)} decisions "
              f"-> {target}" + ("" if gap is None else f"; the bags' recorded stop score within {gap:.4f}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
