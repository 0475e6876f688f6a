"""Training samples from episode records: one per decision with a valid expert label.

Target action: the expert waypoint expressed in the agent frame of the decision's pose (x forward,
y left). Its length is the oracle radius dagger_expert used when recording (by default the
policy's waypoint spacing, 2 x 0.25 m), and it is kept as recorded: the policy's action stats
are fitted to these offsets. `spacing` rescales every offset longer than 1 cm to that length,
keeping its direction, for bags recorded with another oracle radius. The distance target is the
expert's geodesic distance to the goal and the stop target the expert's stop.

History: the past decision points of the episode (every earlier decision, labelled or not: the
agent saw them all), selected with the policy's HistoryBuffer (form, length, stride) and
described with history_geometry; the path distance of a point is the length of the polyline
through the decision poses up to it.

Decision kinds (decision_kinds): "first", "turn" or "straight", by what tells the way at a
sample; hard_decision_weight draws the first two more often, and held-out validation reports
the waypoint error per kind.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..history import HistoryBuffer
from .records import EpisodeRecord

log = logging.getLogger(__name__)

MIN_RESCALE_LENGTH_M = 0.01


@dataclass(frozen=True)
class TrainingSample:
    """One labelled decision: indices into the episode list and targets."""

    episode: int  # index of the EpisodeRecord
    decision: int  # index into that record's decisions
    history: tuple[int, ...]  # decision indices of the selected past points, newest first
    path_distance: float  # path length travelled up to this decision [m]
    action: np.ndarray  # [horizon, 2] expert waypoint offset in the agent frame [m]
    distance: float  # expert geodesic distance to the goal [m]
    stop: bool  # expert stop label


def world_to_agent(point_xyz: Sequence[float], pose: Sequence[float]) -> np.ndarray:
    """Offset (x forward, y left) of a world point from an (x, y, z, yaw) pose."""
    x, y, _, yaw = (float(v) for v in pose)
    dx, dy = float(point_xyz[0]) - x, float(point_xyz[1]) - y
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * dx + s * dy, -s * dx + c * dy], dtype=np.float64)


def path_distances(record: EpisodeRecord) -> np.ndarray:
    """Cumulative horizontal+vertical path length through the decision poses [m]."""
    if not record.decisions:
        return np.zeros(0)
    xyz = np.array([d.pose[:3] for d in record.decisions], dtype=np.float64)
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def samples_from_record(record: EpisodeRecord, episode_index: int, *, history_len: int = 3,
                        history_form: str = "latest", sparse_stride: int = 4, horizon: int = 1,
                        spacing: float | None = None) -> list[TrainingSample]:
    """The training samples of one episode; decisions without a valid label are skipped."""
    if horizon != 1:
        raise ValueError(f"episode bags hold one expert waypoint per decision; horizon must be 1, "
                         f"got {horizon}")
    if spacing is not None and spacing <= 0:
        raise ValueError(f"spacing must be > 0 m, got {spacing}")
    buffer = HistoryBuffer(history_len, history_form, sparse_stride)
    path = path_distances(record)
    index_of_step: dict[int, int] = {}
    samples = []
    skipped = 0
    for i, d in enumerate(record.decisions):
        if d.step in index_of_step:
            raise ValueError(f"episode {record.episode_id} ({record.path}): decision step {d.step} "
                             "appears twice")
        if d.label_valid:
            pose = np.asarray(d.pose, dtype=np.float64)
            waypoint = np.asarray(d.expert_waypoint, dtype=np.float64)
            if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(waypoint))
                    and np.isfinite(d.expert_geodesic_distance)):
                raise ValueError(f"episode {record.episode_id} ({record.path}) decision {d.step}: "
                                 "label_valid but pose, expert waypoint or distance is not finite")
            action = world_to_agent(waypoint, pose)
            length = float(np.linalg.norm(action))
            if spacing is not None and length > MIN_RESCALE_LENGTH_M:
                action *= spacing / length
            history = tuple(index_of_step[e.step] for e in buffer.select())
            samples.append(TrainingSample(
                episode=episode_index, decision=i, history=history, path_distance=float(path[i]),
                action=action.reshape(1, 2).astype(np.float32),
                distance=float(d.expert_geodesic_distance), stop=bool(d.expert_stop),
            ))
        else:
            skipped += 1
        buffer.push({}, d.pose, float(path[i]), d.step)
        index_of_step[d.step] = i
    if skipped:
        log.info("episode %s: %d decision(s) without a valid expert label skipped",
                 record.episode_id, skipped)
    return samples


def build_samples(records: Sequence[EpisodeRecord], config=None, *, spacing: float | None = None,
                  **history) -> list[TrainingSample]:
    """Samples of every record; history settings from a DifNavConfig or keyword arguments."""
    if config is not None:
        history = dict(history_len=config.effective_history_len, history_form=config.history_form,
                       sparse_stride=config.sparse_stride, horizon=config.horizon) | history
    out: list[TrainingSample] = []
    for i, record in enumerate(records):
        out.extend(samples_from_record(record, i, spacing=spacing, **history))
    return out


DECISION_KINDS = ("first", "turn", "straight")
TURN_DEG = 30.0  # a turn: the expert's waypoint leaves the direction of travel by more than this


def angle_error(angle):
    """|angle| wrapped to [0, pi] (radians, elementwise)."""
    return np.abs(np.remainder(angle + math.pi, 2 * math.pi) - math.pi)


def decision_kinds(batch) -> np.ndarray:
    """Per sample of a policy batch (its "action", "history_mask" and "history_geometry"):
    "first" (no history: only the instruction and the panorama tell the way), "turn" (the expert
    leaves the direction of travel, away from the newest past point, by more than TURN_DEG) or
    "straight" (the history alone predicts the waypoint well)."""
    expert = batch["action"][:, 0].numpy()
    has_past = batch["history_mask"][:, 0].numpy().astype(bool) if batch["history_mask"].shape[1] else \
        np.zeros(len(expert), dtype=bool)
    geometry = batch["history_geometry"][:, 0].numpy() if batch["history_geometry"].shape[1] else \
        np.zeros((len(expert), 5), dtype=np.float32)
    travel = np.arctan2(-geometry[:, 1], -geometry[:, 2])  # geometry 1, 2: sin, cos of its bearing
    turn = angle_error(np.arctan2(expert[:, 1], expert[:, 0]) - travel) > math.radians(TURN_DEG)
    return np.where(~has_past, "first", np.where(turn, "turn", "straight"))
