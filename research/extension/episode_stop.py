"""When an episode stops, decision by decision: the one rule that the research agent runs online and
research.stops.stop_rules replays on traces.

Each decision brings the stop signal's verdict (below its threshold or not: the distance head's
stop, or the goal head's distance below goal_stop_m). The episode stops once the verdict has
held at `consecutive` decisions in a row (config.stop_consecutive). Not in the paper, for a
landmark goal head (config.goal_stop_fallback): the distance head's own stop also ends the
episode while the goal head has not yet placed the named landmark within seen_m at any decision
so far (this one included). An instruction that names only a room has no landmark to find, and there the stop is
the distance head's; once the landmark has been in sight, only its distance decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class EpisodeStop:
    consecutive: int = 1
    fallback: bool = False
    seen_m: float = 9.0
    run: int = 0
    seen: bool = False

    def __post_init__(self):
        if self.consecutive < 1:
            raise ValueError(f"consecutive must be >= 1, got {self.consecutive}")
        if not (self.seen_m > 0 and math.isfinite(self.seen_m)):
            raise ValueError(f"seen_m must be a finite number > 0, got {self.seen_m}")

    def reset(self) -> None:
        self.run, self.seen = 0, False

    def update(self, fires: bool, head_fires: bool = False, goal_distance_m: float = math.nan) -> bool:
        """Whether the episode stops at this decision. fires: the stop signal is below its
        threshold; head_fires: the distance head's own stop (read with fallback);
        goal_distance_m: the goal head's distance (NaN without one)."""
        self.run = self.run + 1 if fires else 0
        stop = self.run >= self.consecutive
        if self.fallback:
            self.seen = self.seen or bool(goal_distance_m < self.seen_m)
            stop = stop or (bool(head_fires) and not self.seen)
        return stop
