"""An approximate-time synchroniser in plain Python (no rclpy).

message_filters (ROS's ApproximateTimeSynchronizer) is not in the pip wheels this project
installs (`python -c "import message_filters"` fails there), so the panorama_assembler node
uses this small one instead. It works on integer nanosecond stamps and opaque items:

- every stream keeps its newest queue_size messages;
- each arriving message is a pivot: from every other stream the message whose stamp is nearest
  to it is taken, and when the stamps of that set span at most slop, the set is emitted (its
  stamp: the mean of the set's stamps) and every message up to the used one is dropped from each
  stream, so no message is emitted twice and no set older than an emitted one follows;
- a stream's stamps go forward: a stamp older than the previous one on the same stream means
  the clock jumped back (a bag looped, a simulator restarted, a robot's clock was reset), and
  every queue is cleared (on_jump(stream, seconds_back) is told) so that old and new stamps
  never pair up. An equal stamp replaces the queued message (drivers that do not stamp still
  sync, one set per round of messages).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any


class ApproximateTimeSync:
    def __init__(self, num_streams: int, slop_s: float, queue_size: int = 10,
                 on_jump: Callable[[int, float], None] | None = None):
        if num_streams < 1:
            raise ValueError(f"num_streams must be >= 1, got {num_streams}")
        if not slop_s >= 0:
            raise ValueError(f"slop must be >= 0 seconds, got {slop_s}")
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        self.num_streams = int(num_streams)
        self.slop_ns = int(round(slop_s * 1e9))
        self.queue_size = int(queue_size)
        self.on_jump = on_jump
        self.queues: list[deque] = [deque(maxlen=self.queue_size) for _ in range(self.num_streams)]
        self.last_stamp: list[int | None] = [None] * self.num_streams
        self.jumps = 0

    def reset(self) -> None:
        for queue in self.queues:
            queue.clear()
        self.last_stamp = [None] * self.num_streams

    def add(self, stream: int, stamp_ns: int, item: Any) -> tuple[int, list[Any]] | None:
        """A message of one stream -> (stamp_ns, [item per stream]) when it completes a set."""
        stamp_ns = int(stamp_ns)
        previous = self.last_stamp[stream]
        if previous is not None and stamp_ns < previous:
            self.jumps += 1
            self.reset()
            if self.on_jump is not None:
                self.on_jump(stream, (previous - stamp_ns) / 1e9)
        queue = self.queues[stream]
        if queue and queue[-1][0] == stamp_ns:
            queue[-1] = (stamp_ns, item)
        else:
            queue.append((stamp_ns, item))
        self.last_stamp[stream] = stamp_ns
        return self._match(stream, stamp_ns)

    def _match(self, pivot_stream: int, pivot: int) -> tuple[int, list[Any]] | None:
        chosen = []
        for index, queue in enumerate(self.queues):
            if not queue:
                return None
            if index == pivot_stream:
                chosen.append(len(queue) - 1)
                continue
            best = min(range(len(queue)), key=lambda k: abs(queue[k][0] - pivot))
            chosen.append(best)
        stamps = [self.queues[i][k][0] for i, k in enumerate(chosen)]
        if max(stamps) - min(stamps) > self.slop_ns:
            return None
        items = [self.queues[i][k][1] for i, k in enumerate(chosen)]
        for queue, k in zip(self.queues, chosen):
            for _ in range(k + 1):
                queue.popleft()
        return sum(stamps) // len(stamps), items
