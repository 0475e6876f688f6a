"""Decision rules of the bounds that DifNav is compared with: oracle, random and forward-only.

Each rule takes the agent's pose (x, y, z, yaw) in the odometry frame at every decision and
returns a BoundDecision in the same frame as the navigator's Decision (a waypoint at the
waypoint spacing, or stop). None of them looks at the panorama or the instruction:

- OracleRule: follows the simulator's geodesic expert (/oracle_waypoint) and stops when it
  says stop. Its SR is the upper bound that the episodes, the motion model and the success
  radius allow.
- RandomRule: a uniformly random heading, stop with a fixed probability per decision.
- ForwardRule: straight ahead, stop after a fixed number of moves.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

KINDS = ("oracle", "random", "forward")


@dataclass(frozen=True)
class BoundDecision:
    waypoint_world: np.ndarray  # [3] x, y, z in the odometry frame (z = floor height of the pose)
    stop: bool
    predicted_distance: float  # oracle: geodesic distance to the goal [m]; others NaN
    samples_world: np.ndarray  # [N, 3] the candidates considered (published for the plots)


def _check_pose(pose) -> tuple:
    values = tuple(float(v) for v in pose)
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"pose must be a finite (x, y, z, yaw), got {pose!r}")
    return values


def _check_spacing(spacing: float) -> float:
    spacing = float(spacing)
    if not math.isfinite(spacing) or spacing <= 0:
        raise ValueError(f"waypoint spacing must be a positive number of metres, got {spacing}")
    return spacing


def waypoint_at_heading(pose, heading: float, distance: float) -> np.ndarray:
    """The point `distance` metres from pose along `heading` (radians, counter-clockwise from the
    agent's forward axis), in the world frame at the pose's floor height."""
    x, y, z, yaw = _check_pose(pose)
    angle = yaw + heading
    return np.array([x + distance * math.cos(angle), y + distance * math.sin(angle), z])


def _move(waypoint: np.ndarray, predicted_distance: float = math.nan) -> BoundDecision:
    return BoundDecision(waypoint, False, predicted_distance, waypoint.reshape(1, 3))


def _stop(pose, predicted_distance: float = math.nan) -> BoundDecision:
    here = np.array(pose[:3], dtype=np.float64)
    return BoundDecision(here, True, predicted_distance, np.empty((0, 3)))


class ForwardRule:
    """Straight ahead at the waypoint spacing; stops at the decision after `stop_after` moves."""

    def __init__(self, spacing: float = 0.5, stop_after: int = 20):
        self.spacing = _check_spacing(spacing)
        if int(stop_after) != stop_after or stop_after < 0:
            raise ValueError(f"stop_after must be a whole number of decisions >= 0, got {stop_after}")
        self.stop_after = int(stop_after)
        self.moves = 0

    def reset(self, instruction: str = "") -> None:
        self.moves = 0

    def decide(self, pose) -> BoundDecision:
        pose = _check_pose(pose)
        if self.moves >= self.stop_after:
            return _stop(pose)
        self.moves += 1
        return _move(waypoint_at_heading(pose, 0.0, self.spacing))


class RandomRule:
    """A uniformly random heading at the waypoint spacing; stops with `stop_probability` per
    decision. Each episode's draws are seeded by (seed, instruction), so an episode walks the same
    way whatever episodes ran before it."""

    def __init__(self, spacing: float = 0.5, stop_probability: float = 1.0 / 30.0, seed: int = 0):
        self.spacing = _check_spacing(spacing)
        stop_probability = float(stop_probability)
        if not 0.0 <= stop_probability <= 1.0:
            raise ValueError(f"stop_probability must be in [0, 1], got {stop_probability}")
        if int(seed) != seed or seed < 0:
            raise ValueError(f"seed must be a whole number >= 0, got {seed}")
        self.stop_probability = stop_probability
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def reset(self, instruction: str = "") -> None:
        self.rng = np.random.default_rng([self.seed, zlib.crc32(instruction.encode("utf-8"))])

    def decide(self, pose) -> BoundDecision:
        pose = _check_pose(pose)
        if self.rng.random() < self.stop_probability:
            return _stop(pose)
        heading = self.rng.uniform(-math.pi, math.pi)
        return _move(waypoint_at_heading(pose, heading, self.spacing))


@dataclass(frozen=True)
class OracleAnswer:
    """What /oracle_waypoint returned for one pose."""
    success: bool
    waypoint: tuple  # (x, y, z) in the odometry frame
    geodesic_distance: float
    stop: bool
    message: str = ""


class OracleFailedError(RuntimeError):
    """The oracle could not answer (no episode running, pose off the navigable floor...)."""


class OracleRule:
    """Executes the oracle's answer: its waypoint, or stop when it says stop.

    The oracle's radius is the waypoint spacing, so its waypoints are as far as the other bounds'.
    """

    def __init__(self, spacing: float = 0.5):
        self.spacing = _check_spacing(spacing)

    def reset(self, instruction: str = "") -> None:
        pass

    def decide(self, pose, answer: OracleAnswer) -> BoundDecision:
        pose = _check_pose(pose)
        if not answer.success:
            raise OracleFailedError(f"oracle failed: {answer.message or 'no reason given'}")
        if answer.stop:
            return _stop(pose, float(answer.geodesic_distance))
        waypoint = np.array([float(v) for v in answer.waypoint], dtype=np.float64)
        if waypoint.shape != (3,) or not np.all(np.isfinite(waypoint)):
            raise OracleFailedError(f"oracle waypoint is not a finite (x, y, z): {answer.waypoint!r}")
        return _move(waypoint, float(answer.geodesic_distance))


def make_rule(kind: str, spacing: float = 0.5, stop_probability: float = 1.0 / 30.0,
              stop_after: int = 20, seed: int = 0):
    """The rule of one bound by name (one of KINDS)."""
    if kind == "oracle":
        return OracleRule(spacing)
    if kind == "random":
        return RandomRule(spacing, stop_probability, seed)
    if kind == "forward":
        return ForwardRule(spacing, stop_after)
    raise ValueError(f"unknown baseline kind '{kind}'; expected one of {', '.join(KINDS)}")
