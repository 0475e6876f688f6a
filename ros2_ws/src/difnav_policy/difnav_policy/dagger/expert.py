"""DAgger's expert in the loop, without ROS: what the dagger_expert node does, as plain Python.

Where "the expert" lives:
- difnav_sim.navigation.oracle: the geodesic demonstrator (the label of a pose); the simulator
  answers /oracle_waypoint with it.
- difnav_policy.dagger.mixing: the rule that picks the executed action (the expert's label with
  probability alpha, the policy's proposal otherwise).
- this module, DaggerExpert: the loop around them. It pairs each policy decision (its /policy/stop
  and, unless it stops, its /policy/waypoint_goal, matched by header stamp) with the odometry of
  the latest panorama, asks the oracle for the label of that pose (bounded by oracle_timeout; a
  missing label runs the policy's action, marked label_valid false), mixes, emits the executed
  action (/dagger/decision, then /waypoint_goal or /stop), runs the watchdog (no panorama
  `watchdog` s after an executed goal: the simulator is lost, the bag is closed) and records
  every episode (/episode to /episode_result) as one bag through EpisodeRecorder.
- difnav_policy.nodes.dagger_expert_node: the ROS adapter (parameters, topics, the oracle client,
  timers, message types), which feeds the callbacks below and implements ExpertPort.

Inbound messages are duck-typed (any object with the ROS message's fields, e.g. header.stamp.sec
and .nanosec); they are recorded as they came, through the `serialize` callable. Outbound ones
are the plain DecisionOutput, GoalOutput and StopOutput, which the port turns into messages.
Time comes from the port (header stamps), `clock` (monotonic seconds: the watchdog) and
port.call_later (oracle timeouts), so tests drive all of it with fakes.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

from difnav_common.observation import pose_from_odometry, quaternion_from_yaw

from .mixing import Action, DaggerMixer, MixedDecision

STORAGES = ("mcap", "sqlite3")
# Settings read at every use, so that a parameter set on the running node takes effect.
LIVE_SETTINGS = ("oracle_radius", "oracle_timeout", "watchdog")


def default_bag_dir() -> str:
    """$DIFNAV_DATA_DIR/bags, else ~/.cache/difnav/bags (evaluated when called)."""
    return str(Path(os.environ.get("DIFNAV_DATA_DIR", Path.home() / ".cache" / "difnav")) / "bags")


def stamp_key(stamp) -> tuple[int, int]:
    """(sec, nanosec) of a stamp: the key pairing a decision's /policy/stop and goal."""
    return stamp.sec, stamp.nanosec


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@dataclass
class ExpertSettings:
    """The dagger_expert node's parameters (same names; their descriptions are the node's)."""

    alpha: float = 1.0
    oracle_radius: float = 0.5
    oracle_timeout: float = 5.0
    bag_dir: str = field(default_factory=default_bag_dir)
    storage: str = "mcap"
    seed: int = 0
    expert_only: bool = False
    watchdog: float = 30.0


@dataclass(frozen=True)
class OracleReply:
    """The oracle's answer to one request: a label, or none (failure says why)."""

    expert: Action | None
    geodesic_distance: float = math.nan
    failure: str = ""


@dataclass(frozen=True)
class StopProposal:
    stop: bool
    predicted_distance: float
    threshold: float


@dataclass(frozen=True)
class GoalProposal:
    waypoint: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # quaternion x, y, z, w as the policy sent it


@dataclass(frozen=True)
class DecisionOutput:
    """One /dagger/decision (difnav_msgs/DaggerDecision)."""

    stamp: Any
    frame_id: str
    step: int
    agent_pose: Any  # the odometry's pose message at execution
    policy: Action
    policy_predicted_distance: float
    expert: Action | None  # None: no label (expert_* fields stay at their defaults)
    expert_geodesic_distance: float
    mixed: MixedDecision


@dataclass(frozen=True)
class GoalOutput:
    """One executed /waypoint_goal (geometry_msgs/PoseStamped)."""

    stamp: Any
    frame_id: str
    waypoint: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


@dataclass(frozen=True)
class StopOutput:
    """One executed /stop (difnav_msgs/StopDecision with stop true)."""

    stamp: Any
    frame_id: str
    predicted_distance: float
    threshold: float


class ExpertPort(Protocol):
    """What DaggerExpert needs from its host (the ROS node, or a test's fake)."""

    def now(self) -> Any:
        """The current time as a header stamp (.sec, .nanosec)."""

    def oracle_ready(self) -> bool: ...

    def ask_oracle(self, pose: Any, radius: float, reply: Callable[[OracleReply], None]) -> None:
        """Request the label at `pose` (a Pose message); call reply() once with the answer."""

    def call_later(self, seconds: float, callback: Callable[[], None]) -> Callable[[], None]:
        """Run callback after `seconds`; returns a function that cancels it."""

    def message(self, output: DecisionOutput | GoalOutput | StopOutput) -> Any:
        """The message of an output, as it is recorded and published."""

    def publish(self, topic: str, message: Any) -> None: ...


def bag_name(episode) -> str:
    """split_episodeid_localtime_pid (split "episode" when there is none)."""
    when = time.strftime('%Y%m%d-%H%M%S')
    return f"{episode.split or 'episode'}_{episode.episode_id}_{when}_{os.getpid()}"


def _bag_writer(path: Path, storage: str):
    from ..data.bags import EpisodeBagWriter

    return EpisodeBagWriter(path, storage=storage)


class EpisodeRecorder:
    """The open episode bag, if any. An OSError creating, writing or closing a bag is an error
    in the log, not an exception: recording stops for that episode, earlier bags stay intact.

    serialize: message -> CDR bytes (bytes pass through). writer_factory(path, storage) -> an
    unopened writer with open(), write(topic, msgtype, data, timestamp_ns), close() -> path,
    abort() and .path (default data.bags.EpisodeBagWriter). wall_ns: the bag timestamps.
    """

    def __init__(self, bag_dir, storage: str, serialize: Callable[[Any], bytes], log,
                 writer_factory=None, wall_ns: Callable[[], int] = time.time_ns,
                 topic_types: dict[str, str] | None = None):
        if storage not in STORAGES:
            raise ValueError(f"storage must be mcap or sqlite3, got '{storage}'")
        self.bag_dir = Path(bag_dir)
        self.storage = storage
        self.serialize = serialize
        self.log = log
        self.writer_factory = writer_factory or _bag_writer
        self.wall_ns = wall_ns
        if topic_types is None:
            from ..data.bags import EPISODE_TOPICS as topic_types
        self.topic_types = topic_types
        self.writer = None
        self.bags_written = 0
        self.bag_dir.mkdir(parents=True, exist_ok=True)

    def open(self, name: str) -> None:
        try:
            self.writer = self.writer_factory(self.bag_dir / name, self.storage).open()
        except OSError as error:
            self.log.error(f"cannot create a bag in {self.bag_dir}: {error}")
            self.writer = None

    def record(self, topic: str, msg) -> None:
        if self.writer is None:
            return
        data = msg if isinstance(msg, bytes) else self.serialize(msg)
        try:
            self.writer.write(topic, self.topic_types[topic], data, self.wall_ns())
        except OSError as error:
            self.log.error(f"cannot write bag {self.writer.path}: {error}; recording stops for "
                           "this episode (earlier bags are complete and intact)")
            self.writer.abort()
            self.writer = None

    def close(self, reason: str, summary: str = "") -> None:
        if self.writer is None:
            return
        try:
            path = self.writer.close()
            self.bags_written += 1
            self.log.info(f"bag {path} closed ({reason}){'; ' + summary if summary else ''}")
        except OSError as error:
            self.log.error(f"cannot close bag: {error}")
        self.writer = None


@dataclass
class _Pending:
    """A policy decision (keyed by its stamp) on its way to execution."""

    stop: StopProposal | None = None
    goal: GoalProposal | None = None
    goal_known: bool = False  # the goal arrived (or, for a stand-in decision, is known to be none)
    asked: bool = False  # paired with the odometry and handed to the oracle
    policy: Action | None = None
    pose: tuple | None = None  # (x, y, z, yaw) when asked
    cancel_timeout: Callable[[], None] | None = None


class DaggerExpert:
    """The dagger_expert's logic; the node calls the on_* methods with the messages it receives,
    check_watchdog() every second and close_bag("shutdown") on exit."""

    def __init__(self, settings: ExpertSettings, port: ExpertPort, log, serialize,
                 writer_factory=None, clock: Callable[[], float] = time.monotonic,
                 wall_ns: Callable[[], int] = time.time_ns):
        self.settings = settings
        self.port = port
        self.log = log
        self.clock = clock
        self.mixer = DaggerMixer(settings.alpha, settings.seed)
        if settings.expert_only and self.mixer.alpha != 1.0:
            raise ValueError(f"expert_only needs alpha 1 (got {self.mixer.alpha}): without a "
                             "policy there is no other action to execute")
        self.recorder = EpisodeRecorder(settings.bag_dir, settings.storage, serialize, log,
                                        writer_factory, wall_ns)
        self.episode = None
        self.in_episode = False
        self.panorama_stamp = -1
        self.odometry = None
        self.step = 0
        self.pending: dict[tuple[int, int], _Pending] = {}
        self.waiting_since = None  # clock() when the last goal was executed, until a panorama

    @property
    def bag_dir(self) -> Path:
        return self.recorder.bag_dir

    # ------------------------------------------------------------------------------ episodes
    def close_bag(self, reason: str) -> None:
        self.recorder.close(reason, f"expert fraction so far {self.mixer.expert_fraction:.2f}")

    def on_episode(self, msg) -> None:
        if self.episode is not None and msg.episode_id == self.episode.episode_id and \
                stamp_key(msg.header.stamp) == stamp_key(self.episode.header.stamp):
            return  # the same /episode again (transient local: a late joiner's copy)
        self.close_bag("next episode started")
        for entry in self.pending.values():  # decisions of the previous episode are dropped
            if entry.cancel_timeout is not None:
                entry.cancel_timeout()
        self.episode, self.step, self.pending = msg, 0, {}
        self.in_episode = True
        if self.settings.expert_only and self.panorama_stamp >= stamp_ns(msg.header):
            self._act_as_policy()  # the episode's first panorama came in before /episode
        self.recorder.open(bag_name(msg))
        self.recorder.record("/episode", msg)

    def on_result(self, msg) -> None:
        if self.episode is None or msg.episode_id != self.episode.episode_id or not self.in_episode:
            return  # the end of an episode this node did not record
        self.recorder.record("/episode_result", msg)
        self.in_episode = False
        self.close_bag(f"episode ended: {msg.end_reason}")
        self.waiting_since = None

    def on_panorama(self, data, stamp: int) -> None:
        """data: the panorama as received (recorded as is); stamp: its header stamp [ns]. The
        simulator's re-publication of the observation at hand (the same stamp) is a repeat:
        neither recorded nor acted on."""
        if stamp == self.panorama_stamp:
            return
        self.recorder.record("/panorama", data)
        self.waiting_since = None
        self.panorama_stamp = stamp
        if self.settings.expert_only and self.in_episode:
            self._act_as_policy()

    def on_odometry(self, msg) -> None:
        if self.odometry is not None and stamp_ns(msg.header) == stamp_ns(self.odometry.header):
            return  # a re-publication (see on_panorama)
        self.odometry = msg
        self.recorder.record("/odom", msg)
        for key in [k for k, entry in self.pending.items() if not entry.asked]:
            self._maybe_decide(key)

    def on_instruction(self, msg) -> None:
        self.recorder.record("/instruction", msg)

    def check_watchdog(self) -> None:
        limit = self.settings.watchdog
        if self.waiting_since is not None and self.clock() - self.waiting_since > limit:
            self.log.error(f"no panorama {limit:.0f} s after the executed action: "
                           "simulator lost; closing the episode bag")
            self.close_bag("simulator lost")
            self.waiting_since = None

    # ------------------------------------------------------------------------------ decisions
    def on_policy_stop(self, msg) -> None:
        self.recorder.record("/policy/stop", msg)
        key = stamp_key(msg.header.stamp)
        self.pending.setdefault(key, _Pending()).stop = StopProposal(
            bool(msg.stop), float(msg.predicted_distance), float(msg.threshold))
        self._maybe_decide(key)

    def on_policy_goal(self, msg) -> None:
        self.recorder.record("/policy/waypoint_goal", msg)
        key = stamp_key(msg.header.stamp)
        p, q = msg.pose.position, msg.pose.orientation
        entry = self.pending.setdefault(key, _Pending())
        entry.goal = GoalProposal((float(p.x), float(p.y), float(p.z)),
                                  (float(q.x), float(q.y), float(q.z), float(q.w)))
        entry.goal_known = True
        self._maybe_decide(key)

    def _act_as_policy(self) -> None:
        """expert_only: stand in for the policy with an empty proposal (stop false)."""
        key = stamp_key(self.port.now())
        self.pending[key] = _Pending(stop=StopProposal(False, math.nan, math.nan), goal_known=True)
        self._maybe_decide(key)

    def _maybe_decide(self, key) -> None:
        entry = self.pending.get(key)
        if entry is None or entry.stop is None or entry.asked or \
                (not entry.stop.stop and not entry.goal_known):
            return  # incomplete (a goal is still to come), or on its way already
        if self.episode is None:
            self.log.warning("policy decision before any episode: ignored")
            self.pending.pop(key, None)
            return
        if self.odometry is None or stamp_ns(self.odometry.header) < self.panorama_stamp:
            return  # the odometry of the latest panorama is not in yet: on_odometry retries
        entry.asked = True
        pose = pose_from_odometry(self.odometry)
        waypoint = entry.goal.waypoint if entry.goal is not None else tuple(pose[:3])
        entry.policy, entry.pose = Action(waypoint, entry.stop.stop), pose
        if not self.port.oracle_ready():
            self.log.warning("oracle not available: label missing, policy action runs")
            self._execute(key, None)
            return
        entry.cancel_timeout = self.port.call_later(self.settings.oracle_timeout,
                                                    lambda k=key: self._on_oracle_timeout(k))
        self.port.ask_oracle(self.odometry.pose.pose, float(self.settings.oracle_radius),
                             lambda reply, k=key: self._on_oracle_reply(k, reply))

    def _on_oracle_reply(self, key, reply: OracleReply) -> None:
        if key not in self.pending:
            return  # timed out (or dropped with its episode) before the answer came
        if reply.expert is None:
            self.log.warning(f"oracle failed ({reply.failure}): label missing, policy action runs")
            self._execute(key, None)
            return
        self._execute(key, reply.expert, reply.geodesic_distance)

    def _on_oracle_timeout(self, key) -> None:
        if key not in self.pending:
            return
        self.log.warning("oracle timed out: label marked missing, policy action runs")
        self._execute(key, None)

    def _execute(self, key, expert: Action | None, geodesic_distance: float = math.nan) -> None:
        entry = self.pending.pop(key)
        if entry.cancel_timeout is not None:
            entry.cancel_timeout()
        policy, pose, stop = entry.policy, entry.pose, entry.stop
        mixed = self.mixer.mix(policy, expert)
        executed = mixed.executed
        now = self.port.now()
        frame = self.odometry.header.frame_id or "odom"
        self._emit("/dagger/decision", DecisionOutput(
            now, frame, self.step, self.odometry.pose.pose, policy, stop.predicted_distance, expert,
            float(geodesic_distance), mixed))
        self.step += 1
        if executed.stop:
            self._emit("/stop", StopOutput(now, frame, stop.predicted_distance, stop.threshold))
            return
        if mixed.expert_executed or entry.goal is None:  # face the waypoint
            orientation = quaternion_from_yaw(math.atan2(executed.waypoint[1] - pose[1],
                                                         executed.waypoint[0] - pose[0]))
        else:  # the policy's goal as it was sent: its heading may be a turn in place
            orientation = entry.goal.orientation
        self._emit("/waypoint_goal", GoalOutput(now, frame, executed.waypoint, orientation))
        self.waiting_since = self.clock()

    def _emit(self, topic: str, output) -> None:
        message = self.port.message(output)
        self.recorder.record(topic, message)
        self.port.publish(topic, message)
