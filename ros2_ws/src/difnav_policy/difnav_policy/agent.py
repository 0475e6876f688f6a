"""NavigatorAgent: the per-episode decision maker that the ROS navigator node wraps.

decide() validates one panorama against the checkpoint's config, encodes it with the frozen
encoders, builds the policy batch from the history buffer, samples waypoints, converts the
executed one from the agent frame to the world frame with the pose, and records this decision
point into the history. The episode stops at the first decision whose stop fires.

A subclass extends the loop through policy_batch (what the policy reads at a decision) and
episode_stops (whether a decision ends the episode); research/ does so for its diagnosis
controls and multi-decision stops.
"""

from __future__ import annotations

import logging
import math
import time
import zlib
from dataclasses import dataclass

import numpy as np
import torch

from .checkpoint import observation_spec
from .history import HistoryBuffer, build_policy_batch
from .model.policy import DifNavPolicy

log = logging.getLogger(__name__)


class InvalidObservationError(ValueError):
    """An observation does not match what the checkpoint expects."""


@dataclass
class Decision:
    waypoint_world: np.ndarray  # [3] x, y, z in the world frame (z = floor height of the pose)
    samples_world: np.ndarray  # [N, 3] every sampled waypoint in the world frame
    stop: bool
    predicted_distance: float  # the stop score: normalised distance (or 1 - p(stop))
    threshold: float  # stop when predicted_distance < threshold
    latency_s: float
    waypoint_agent: np.ndarray  # [horizon, 2] executed action in the agent frame, metres
    predicted_distance_m: float  # metres (NaN for the classification stop modes)
    heading_world: float = math.nan  # yaw [rad] to face after the move (turns in place: the new yaw)
    goal_distance_m: float = math.nan  # the auxiliary goal head's distance [m] (NaN without one)


def episode_seed(seed: int, instruction: str) -> int:
    """The sampler seed of one episode, from the run's seed and the instruction: the same in
    process and in the ROS graph, whatever ran before."""
    return (int(seed) * 1_000_003 + zlib.crc32(instruction.encode())) % (2 ** 63)


# A waypoint closer than this to the agent is a turn in place: it has no direction of its own.
IN_PLACE_M = 0.01


def goal_heading(offset: np.ndarray, pose, turn: float | None = None) -> float:
    """World yaw of a goal: the pose's yaw plus the turn of a discrete action, else the direction
    of the agent-frame offset (the current yaw when the offset is too short to have one)."""
    yaw = float(pose[3])
    if turn is not None:
        return math.remainder(yaw + turn, 2.0 * math.pi)
    if math.hypot(float(offset[0]), float(offset[1])) < IN_PLACE_M:
        return yaw
    return math.remainder(yaw + math.atan2(float(offset[1]), float(offset[0])), 2.0 * math.pi)


def agent_to_world(offsets: np.ndarray, pose) -> np.ndarray:
    """(dx forward, dy left) [..., 2] in the agent frame -> world (x, y, z) [..., 3]."""
    x, y, z, yaw = (float(v) for v in pose)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = offsets[..., 0], offsets[..., 1]
    out = np.empty(offsets.shape[:-1] + (3,), dtype=np.float64)
    out[..., 0] = x + c * dx - s * dy
    out[..., 1] = y + s * dx + c * dy
    out[..., 2] = z
    return out


def resize_views(views: np.ndarray, hw) -> np.ndarray:
    """[V, H, W, 3] uint8 rgb (antialiased bilinear) or [V, H, W] float depth (area average when
    shrinking, nearest when enlarging, so no depth is invented between surfaces) -> [V, *hw, ...]."""
    tensor = torch.from_numpy(np.ascontiguousarray(views))
    size = (int(hw[0]), int(hw[1]))
    if views.ndim == 4:
        x = tensor.permute(0, 3, 1, 2).float()
        x = torch.nn.functional.interpolate(x, size=size, mode="bilinear", antialias=True,
                                            align_corners=False)
        return x.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous().numpy()
    x = tensor[:, None].float()
    shrink = views.shape[1] >= size[0] and views.shape[2] >= size[1]
    x = torch.nn.functional.interpolate(x, size=size, mode="area" if shrink else "nearest")
    return x[:, 0].numpy()


class NavigatorAgent:
    def __init__(self, policy: DifNavPolicy, device: str = "cpu", num_samples: int | None = None,
                 seed: int | None = None, optimize: bool = True, logger=None):
        """num_samples: waypoint samples per decision (None: the checkpoint's config.num_samples).
        optimize: trace the U-Net and EfficientNet for speed (a few seconds at the first decision).
        logger: anything with info(str) and warning(str), e.g. a ROS node's logger."""
        self.log = log if logger is None else logger
        if num_samples is None:
            num_samples = policy.config.num_samples
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        self.policy = policy.to(device).eval()
        if optimize:
            self.policy.optimize_for_inference(num_samples)
        self.config = policy.config
        self.observation = observation_spec(self.config)  # what decide() expects of a panorama
        self.device = torch.device(device)
        self.num_samples = int(num_samples)
        self.generator = torch.Generator(device="cpu")
        if seed is not None:
            self.generator.manual_seed(int(seed))
        else:
            self.generator.seed()
        self.history = HistoryBuffer(self.config.history_len, self.config.history_form, self.config.sparse_stride)
        self.instruction: str | None = None
        self._instr = None
        self.step = 0
        self.path_distance = 0.0
        self._last_position: np.ndarray | None = None
        self.invalid_depth_count = 0
        self._resized_from: set = set()

    def reset(self, instruction: str, seed: int | None = None) -> None:
        """A new episode with this instruction. seed: reseed the sampler, so that this episode's
        samples do not depend on how many decisions earlier episodes took (None: the stream goes
        on)."""
        if not isinstance(instruction, str) or not instruction.strip():
            raise ValueError("instruction must be a non-empty string")
        if seed is not None:
            self.generator.manual_seed(int(seed))
        self.instruction = instruction
        enc = self.policy.encode_instruction_frozen([instruction])
        self._instr = {"tokens": enc["tokens"][0], "mask": enc["mask"][0]}
        self.history.reset()
        self.step = 0
        self.path_distance = 0.0
        self._last_position = None
        self.invalid_depth_count = 0

    def _validate(self, rgb, depth, headings, pose):
        cfg = self.config
        rgb = np.asarray(rgb)
        depth = np.asarray(depth)
        headings = np.asarray(headings, dtype=np.float64).reshape(-1)
        pose = np.asarray(pose, dtype=np.float64).reshape(-1)
        v = cfg.num_views
        if rgb.dtype != np.uint8:
            raise InvalidObservationError(f"rgb must be uint8, got {rgb.dtype}")
        if rgb.ndim != 4 or rgb.shape[0] != v or rgb.shape[3] != 3:
            raise InvalidObservationError(f"rgb must be [{v}, H, W, 3] (the checkpoint's {v} views), got {rgb.shape}")
        if min(rgb.shape[1:3]) < 1:
            raise InvalidObservationError(f"rgb views are empty: {rgb.shape}")
        if not np.issubdtype(depth.dtype, np.floating):
            raise InvalidObservationError(f"depth must be float metres, got {depth.dtype}")
        if depth.ndim != 3 or depth.shape[0] != v:
            raise InvalidObservationError(f"depth must be [{v}, H, W], got {depth.shape}")
        if min(depth.shape[1:3]) < 1:
            raise InvalidObservationError(f"depth views are empty: {depth.shape}")
        if headings.shape != (v,) or not np.all(np.isfinite(headings)):
            raise InvalidObservationError(f"headings must be {v} finite angles, got {headings}")
        if pose.shape != (4,) or not np.all(np.isfinite(pose)):
            raise InvalidObservationError(f"pose must be finite (x, y, z, yaw), got {pose}")
        bad = ~np.isfinite(depth)
        if bad.any():
            self.invalid_depth_count += 1
            self.log.warning(f"depth has {int(bad.sum())} NaN/inf pixels; replaced by max depth "
                             f"{cfg.max_depth:.1f} m ({self.invalid_depth_count} panoramas so far)")
            depth = np.where(bad, cfg.max_depth, depth)
        rgb = self._fit("rgb", rgb, cfg.rgb_hw)
        depth = self._fit("depth", depth.astype(np.float32, copy=False), cfg.depth_hw)
        return rgb, depth, headings, pose

    def _fit(self, what: str, views: np.ndarray, hw) -> np.ndarray:
        """Resize views to the checkpoint's resolution (a robot camera never matches a
        checkpoint); logged once per source resolution."""
        if tuple(views.shape[1:3]) == tuple(hw):
            return views
        key = (what, tuple(views.shape[1:3]))
        if key not in self._resized_from:
            self._resized_from.add(key)
            self.log.info(f"{what} views of {views.shape[2]}x{views.shape[1]} are resized to the "
                          f"checkpoint's {hw[1]}x{hw[0]}")
        return resize_views(views, hw)

    def policy_batch(self, feats: dict[str, torch.Tensor], headings: np.ndarray, pose: np.ndarray) -> dict:
        """The policy batch of this decision: the panorama's frozen features, the history, the
        instruction and the episode's progress so far (history.build_policy_batch)."""
        return build_policy_batch(feats, self.history.select(), headings, self._instr, pose, self.path_distance,
                                  self.step, self.config.effective_history_len)

    def episode_stops(self, out) -> bool:
        """Whether this decision's policy output (ActOutput, batch of one) ends the episode."""
        return bool(out.stop[0])

    def decide(self, rgb, depth, headings, pose) -> Decision:
        """One decision on a panorama (rgb uint8 [V, H, W, 3], depth float metres [V, H, W],
        headings [V] rad) at pose (x, y, z, yaw) in the world frame."""
        if self._instr is None:
            raise RuntimeError("call reset(instruction) before decide()")
        t0 = time.perf_counter()
        rgb, depth, headings, pose = self._validate(rgb, depth, headings, pose)
        if self._last_position is not None:
            self.path_distance += float(np.linalg.norm(pose[:3] - self._last_position))
        self._last_position = pose[:3].copy()
        feats = self.policy.encode_panorama_frozen(
            torch.from_numpy(np.ascontiguousarray(rgb))[None], torch.from_numpy(depth)[None]
        )
        batch = self.policy_batch(feats, headings, pose)
        out = self.policy.act(batch, num_samples=self.num_samples, generator=self.generator)
        self.history.push({k: v[0] for k, v in feats.items()}, pose, self.path_distance, self.step)
        self.step += 1
        chosen = out.chosen[0].cpu().numpy().astype(np.float64)
        first = out.samples[0, :, 0].cpu().numpy().astype(np.float64)
        turn = None if out.turn is None else float(out.turn[0])
        goal_distance = math.nan if out.goal_distance is None else float(out.goal_distance[0])
        stop = self.episode_stops(out)
        return Decision(
            waypoint_world=agent_to_world(chosen[0], pose),
            samples_world=agent_to_world(first, pose),
            stop=stop,
            predicted_distance=float(out.stop_score[0]),
            threshold=float(out.threshold),
            latency_s=time.perf_counter() - t0,
            waypoint_agent=chosen,
            predicted_distance_m=float(out.predicted_distance[0]),
            heading_world=goal_heading(chosen[0], pose, turn),
            goal_distance_m=goal_distance,
        )
