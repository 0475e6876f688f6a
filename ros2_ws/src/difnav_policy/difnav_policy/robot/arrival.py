"""When a navigator on a robot may decide again: the asynchronous decision mode's arrival gate.

In lock-step simulation every panorama follows an executed waypoint. A robot streams its cameras
while it drives, and needs seconds to reach a waypoint 0.5 m away, so a decision on every
panorama would replan from half-way poses. As the published deployments do (the sim-to-real
VLN-CE work waits for move_base's result; StreamVLN replans once the pose error is under a
tolerance; Nav2's goal checker uses 0.25 m), after each waypoint the navigator waits for
arrival, then decides on the first panorama stamped after it:

- reached: odometry within `tolerance` of the waypoint (in the plane);
- no progress: the distance has not shrunk by `min_progress` for `no_progress_timeout` (an
  obstacle, a controller that gave up);
- timeout: `timeout` since the waypoint was sent.

Times are the odometry's own stamps (the robot's clock, simulated or not), so the gate does not
depend on machine load. Plain Python: the navigator node feeds it odometry and panorama stamps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

REACHED, NO_PROGRESS, TIMEOUT = "reached", "no progress", "timeout"


@dataclass(frozen=True)
class ArrivalConfig:
    """Args:
        tolerance: Distance to the waypoint [m] that counts as arrived (Nav2's goal checker:
            0.25). Default 0.25.
        timeout: Seconds after the waypoint was sent after which the robot counts as arrived
            wherever it is. Default 30.
        no_progress_timeout: Seconds without the distance shrinking by min_progress after which
            the robot counts as arrived. Default 5.
        min_progress: What counts as progress [m]. Default 0.05.
    """

    tolerance: float = 0.25
    timeout: float = 30.0
    no_progress_timeout: float = 5.0
    min_progress: float = 0.05

    def __post_init__(self):
        for name in ("tolerance", "timeout", "no_progress_timeout", "min_progress"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"arrival {name} must be a positive number, got {value!r}")


class ArrivalGate:
    """Between a waypoint and its arrival the gate is closed; after arrival it opens for
    panoramas stamped after the arrival's odometry."""

    def __init__(self, config: ArrivalConfig | None = None):
        self.config = config or ArrivalConfig()
        self.reset()

    def reset(self, t: float = -math.inf) -> None:
        """A new instruction at time t [s]: the first decision is on a panorama taken after it
        (not one of before the instruction, which may show another place: a robot carried to
        the start of a route, a simulator's new episode)."""
        self.goal = None
        self.arrived_at = t
        self.reason = None

    @property
    def waiting(self) -> bool:
        return self.goal is not None

    def goal_sent(self, xy, t: float) -> None:
        """A waypoint was published at time t [s] (the stamp of the odometry it was planned
        from): the gate closes until arrival."""
        x, y = float(xy[0]), float(xy[1])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(t)):
            raise ValueError(f"waypoint {xy!r} at {t!r} is not finite")
        self.goal = (x, y)
        self.sent_at = self.progress_at = t
        self.best = math.inf
        self.reason = None

    def update(self, xy, t: float) -> str | None:
        """Odometry (x, y) at time t [s]. Returns the arrival's reason when this pose completes
        the waypoint (REACHED, NO_PROGRESS or TIMEOUT), else None. A pose that is not finite is
        ignored."""
        if self.goal is None:
            return None
        x, y = float(xy[0]), float(xy[1])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(t)):
            return None
        if t < self.sent_at:
            # the clock went back (a restarted simulator or bag): measure from here
            self.sent_at = self.progress_at = t
            self.best = math.inf
        distance = math.hypot(x - self.goal[0], y - self.goal[1])
        if distance < self.best - self.config.min_progress or self.best == math.inf:
            self.best, self.progress_at = distance, t
        if distance <= self.config.tolerance:
            reason = REACHED
        elif t - self.sent_at >= self.config.timeout:
            reason = TIMEOUT
        elif t - self.progress_at >= self.config.no_progress_timeout:
            reason = NO_PROGRESS
        else:
            return None
        self.goal, self.arrived_at, self.reason = None, t, reason
        self.waited = t - self.sent_at
        return reason

    def accepts(self, stamp: float) -> bool:
        """Whether a panorama stamped `stamp` [s] may be decided on: not while a waypoint is
        being driven to, and only one taken after the arrival."""
        return self.goal is None and stamp > self.arrived_at
