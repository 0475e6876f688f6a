"""History trajectory of past decision points and the policy batch built from it.

The paper encodes the three most recent decision points as the history trajectory T_t. Each
point keeps the frozen features of the panorama seen there (re-encoded by the trainable
panorama encoder at every decision, so those weights receive gradients through history too),
its pose and the cumulative path length and decision step at which it was reached.

Geometry of a past point seen from the current agent (DifNav's normalisation):
  [Euclidean distance / 30, sin(bearing), cos(bearing), path distance / 30, steps / 10]
where bearing is the direction to the past point in the current agent frame (x forward,
y left, counter-clockwise positive), path distance is the length travelled since that point
and steps the number of decisions since. A point at the agent's own position has bearing 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import math

import numpy as np
import torch

HISTORY_FORMS = ("latest", "sparse", "current_only")
HISTORY_GEOMETRY_DIM = 5
DISTANCE_SCALE_M = 30.0
STEP_SCALE = 10.0


@dataclass
class HistoryEntry:
    """One past decision point.

    feats: frozen panorama features of that point, one tensor per key without a batch axis
    (e.g. {'rgb': [V, D], 'depth': [V, 1, h, w]}), as returned by
    DifNavPolicy.encode_panorama_frozen(...)[key][0].
    pose: (x, y, z, yaw) in the world frame.
    """

    feats: dict[str, torch.Tensor]
    pose: tuple[float, float, float, float]
    path_distance: float
    step: int


def _as_pose_array(poses, name: str) -> np.ndarray:
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name} must be (x, y, z, yaw) or [H, 4], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf: {arr}")
    return arr


PROGRESS_DIM = 2
PROGRESS_STEP_SCALE = 75.0  # DifNav's decision limit


GOAL_DIM = 3
GOAL_SCALE_M = 10.0


def goal_vector(goal_xyz, pose) -> list[float]:
    """[forward / 10 m, left / 10 m, straight-line distance / 10 m] of the goal in the agent
    frame: the goal head's training target (model/goal_head.py)."""
    x, y, _, yaw = (float(v) for v in pose)
    dx, dy = float(goal_xyz[0]) - x, float(goal_xyz[1]) - y
    c, s = math.cos(yaw), math.sin(yaw)
    forward, left = c * dx + s * dy, -s * dx + c * dy
    return [forward / GOAL_SCALE_M, left / GOAL_SCALE_M, math.hypot(dx, dy) / GOAL_SCALE_M]


def episode_progress(current_step: int, current_path_distance: float) -> list[float]:
    """[decisions so far / 75, path length so far / 30 m]: how far the episode has come, the
    input of config.episode_progress."""
    return [float(current_step) / PROGRESS_STEP_SCALE, float(current_path_distance) / DISTANCE_SCALE_M]


def history_geometry(
    current_pose,
    past_poses,
    current_path_distance: float,
    past_path_distances,
    current_step: int,
    past_steps,
) -> np.ndarray:
    """Geometry features [H, 5] of past decision points relative to the current pose."""
    cur = _as_pose_array(current_pose, "current_pose")[0]
    past = np.asarray(past_poses, dtype=np.float64).reshape(-1, 4) if len(past_poses) else np.zeros((0, 4))
    past = _as_pose_array(past, "past_poses") if len(past) else past
    past_path = np.asarray(past_path_distances, dtype=np.float64).reshape(-1)
    past_steps_arr = np.asarray(past_steps, dtype=np.float64).reshape(-1)
    h = past.shape[0]
    if past_path.shape[0] != h or past_steps_arr.shape[0] != h:
        raise ValueError(
            f"past_poses ({h}), past_path_distances ({past_path.shape[0]}) and past_steps "
            f"({past_steps_arr.shape[0]}) must have the same length"
        )
    out = np.zeros((h, HISTORY_GEOMETRY_DIM), dtype=np.float32)
    if h == 0:
        return out
    delta = past[:, :3] - cur[:3]
    euclid = np.linalg.norm(delta, axis=1)
    c, s = np.cos(cur[3]), np.sin(cur[3])
    fwd = c * delta[:, 0] + s * delta[:, 1]
    left = -s * delta[:, 0] + c * delta[:, 1]
    bearing = np.arctan2(left, fwd)
    out[:, 0] = euclid / DISTANCE_SCALE_M
    out[:, 1] = np.sin(bearing)
    out[:, 2] = np.cos(bearing)
    out[:, 3] = (float(current_path_distance) - past_path) / DISTANCE_SCALE_M
    out[:, 4] = (float(current_step) - past_steps_arr) / STEP_SCALE
    return out


class HistoryBuffer:
    """Past decision points of one episode; select() gives the ones the policy sees.

    form "latest": the history_len most recent points; "sparse": every sparse_stride-th point
    counting back from the most recent (paper: every fourth waypoint), at most history_len;
    "current_only": no history. Selected entries are ordered newest first.
    """

    def __init__(self, history_len: int = 3, form: str = "latest", sparse_stride: int = 4):
        if form not in HISTORY_FORMS:
            raise ValueError(f"history form must be one of {HISTORY_FORMS}, got {form!r}")
        if history_len < 0:
            raise ValueError(f"history_len must be >= 0, got {history_len}")
        if sparse_stride < 1:
            raise ValueError(f"sparse_stride must be >= 1, got {sparse_stride}")
        self.history_len = int(history_len)
        self.form = form
        self.sparse_stride = int(sparse_stride)
        self._entries: list[HistoryEntry] = []

    @property
    def capacity(self) -> int:
        if self.form == "sparse":
            return max(1, (self.history_len - 1) * self.sparse_stride + 1)
        return self.history_len

    def __len__(self) -> int:
        return len(self._entries)

    def reset(self) -> None:
        self._entries.clear()

    def push(self, feats: Mapping[str, torch.Tensor], pose, path_distance: float, step: int) -> None:
        pose_arr = _as_pose_array(pose, "pose")[0]
        entry = HistoryEntry(
            feats={k: v.detach().cpu() for k, v in feats.items()},
            pose=tuple(float(x) for x in pose_arr),
            path_distance=float(path_distance),
            step=int(step),
        )
        self._entries.append(entry)
        cap = self.capacity
        if len(self._entries) > cap:
            del self._entries[: len(self._entries) - cap]

    def select(self) -> list[HistoryEntry]:
        if self.form == "current_only" or self.history_len == 0:
            return []
        newest_first = self._entries[::-1]
        if self.form == "sparse":
            newest_first = newest_first[:: self.sparse_stride]
        return newest_first[: self.history_len]


def build_policy_batch(
    current_feats: Mapping[str, torch.Tensor],
    history_entries: Sequence[HistoryEntry],
    headings,
    instr: Mapping[str, torch.Tensor],
    current_pose,
    current_path_distance: float,
    current_step: int,
    history_len: int,
    action=None,
    distance: float | None = None,
    stop: bool | None = None,
    goal=None,
) -> dict[str, torch.Tensor]:
    """The batch dict of DifNavPolicy.compute_loss / act for one sample (batch axis of size 1).

    current_feats: frozen panorama features as returned by encode_panorama_frozen for one
    panorama (each tensor with a leading batch axis of 1). history_entries: newest first, at most history_len (missing slots are
    zero-filled and masked out). instr: {'tokens': [L, 384] or [1, L, 384], 'mask': [L] or
    [1, L]}. action [horizon, 2] metres in the agent frame, distance metres to the goal and stop
    the expert stop label are added when given (training samples). goal: the episode's goal,
    a world point, given as goal_vector in the agent frame (the goal head's target).
    """
    if len(history_entries) > history_len:
        raise ValueError(f"{len(history_entries)} history entries for history_len {history_len}")
    batch: dict[str, torch.Tensor] = {}
    for key, cur in current_feats.items():
        if cur.dim() < 2 or cur.shape[0] != 1:
            raise ValueError(
                f"current feature {key!r} must have a leading batch axis of 1, got {tuple(cur.shape)}"
            )
        cur = cur.detach().cpu()[0]
        slots = [cur]
        for i in range(history_len):
            if i < len(history_entries):
                past = history_entries[i].feats.get(key)
                if past is None:
                    raise ValueError(f"history entry {i} lacks feature key {key!r}")
                if past.shape != cur.shape:
                    raise ValueError(
                        f"history entry {i} feature {key!r} has shape {tuple(past.shape)}, "
                        f"current has {tuple(cur.shape)}"
                    )
                slots.append(past.to(cur.dtype))
            else:
                slots.append(torch.zeros_like(cur))
        batch[f"pano_{key}"] = torch.stack(slots)[None]
    mask = torch.zeros(1, history_len, dtype=torch.bool)
    mask[0, : len(history_entries)] = True
    batch["history_mask"] = mask
    geom = np.zeros((history_len, HISTORY_GEOMETRY_DIM), dtype=np.float32)
    if history_entries:
        geom[: len(history_entries)] = history_geometry(
            current_pose,
            [e.pose for e in history_entries],
            current_path_distance,
            [e.path_distance for e in history_entries],
            current_step,
            [e.step for e in history_entries],
        )
    batch["history_geometry"] = torch.from_numpy(geom)[None]
    batch["progress"] = torch.tensor([episode_progress(current_step, current_path_distance)])
    if goal is not None:
        batch["goal"] = torch.tensor([goal_vector(goal, current_pose)], dtype=torch.float32)
    batch["headings"] = torch.as_tensor(np.asarray(headings, dtype=np.float32)).reshape(1, -1)
    tokens = instr["tokens"].detach().cpu().float()
    imask = instr["mask"].detach().cpu().bool()
    if tokens.dim() == 2:
        tokens, imask = tokens[None], imask[None]
    batch["instr_tokens"] = tokens
    batch["instr_mask"] = imask
    if action is not None:
        act = torch.as_tensor(np.asarray(action, dtype=np.float32))
        if act.dim() != 2 or act.shape[1] != 2:
            raise ValueError(f"action must be [horizon, 2], got shape {tuple(act.shape)}")
        batch["action"] = act[None]
    if distance is not None:
        batch["distance"] = torch.tensor([float(distance)], dtype=torch.float32)
    if stop is not None:
        batch["stop"] = torch.tensor([bool(stop)], dtype=torch.bool)
    return batch


def collate_policy_batches(samples: Sequence[Mapping[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Concatenate one-sample batches along the batch axis, padding instructions to the longest."""
    if not samples:
        raise ValueError("collate_policy_batches needs at least one sample")
    keys = set(samples[0])
    for i, s in enumerate(samples):
        if set(s) != keys:
            raise ValueError(f"sample {i} has keys {sorted(s)}, sample 0 has {sorted(keys)}")
    out: dict[str, torch.Tensor] = {}
    max_len = max(s["instr_tokens"].shape[1] for s in samples)
    tokens, masks = [], []
    for s in samples:
        t, m = s["instr_tokens"], s["instr_mask"]
        pad = max_len - t.shape[1]
        if pad:
            t = torch.cat([t, t.new_zeros(t.shape[0], pad, t.shape[2])], dim=1)
            m = torch.cat([m, m.new_zeros(m.shape[0], pad)], dim=1)
        tokens.append(t)
        masks.append(m)
    out["instr_tokens"] = torch.cat(tokens)
    out["instr_mask"] = torch.cat(masks)
    for key in keys - {"instr_tokens", "instr_mask"}:
        out[key] = torch.cat([s[key] for s in samples])
    return out
