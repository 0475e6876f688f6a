"""DaggerExpert, the dagger_expert node's logic, driven without ROS: plain stand-ins for the
messages, a fake port (oracle, timers, publishers), a fake bag writer and fake clocks."""

import math
from types import SimpleNamespace as NS

import pytest

from difnav_policy.dagger.expert import (DaggerExpert, DecisionOutput, EpisodeRecorder,
                                         ExpertSettings, GoalOutput, OracleReply, StopOutput,
                                         bag_name)
from difnav_policy.dagger.mixing import Action

S = 1_000_000_000


# ---------------------------------------------------------------------------------- stand-ins
def stamp(ns):
    return NS(sec=ns // S, nanosec=ns % S)


def header(ns, frame=""):
    return NS(stamp=stamp(ns), frame_id=frame)


def episode(episode_id="e1", ns=5 * S, split="train"):
    return NS(header=header(ns), episode_id=episode_id, split=split)


def result(episode_id="e1", end_reason="stop"):
    return NS(episode_id=episode_id, end_reason=end_reason)


def odometry(ns, x=0.0, y=0.0, frame="odom"):
    pose = NS(position=NS(x=x, y=y, z=0.0), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))
    return NS(header=header(ns, frame), pose=NS(pose=pose))


def policy_stop(ns, stop=False, predicted_distance=0.7, threshold=0.3):
    return NS(header=header(ns, "odom"), stop=stop, predicted_distance=predicted_distance,
              threshold=threshold)


def policy_goal(ns, x, y, orientation=(0.0, 0.0, 0.6, 0.8)):
    q = NS(x=orientation[0], y=orientation[1], z=orientation[2], w=orientation[3])
    return NS(header=header(ns, "odom"), pose=NS(position=NS(x=x, y=y, z=0.0), orientation=q))


class FakePort:
    """ROS clock, oracle client, one-shot timers on fake time, publishers."""

    def __init__(self):
        self.ros_ns = 100 * S
        self.ready = True
        self.requests = []  # [pose, radius, reply]
        self.timers = []  # [due, callback, cancelled]
        self.time = 0.0
        self.published = []  # (topic, output)

    def now(self):
        self.ros_ns += 1_000_000
        return stamp(self.ros_ns)

    def oracle_ready(self):
        return self.ready

    def ask_oracle(self, pose, radius, reply):
        self.requests.append((pose, radius, reply))

    def answer(self, reply, index=-1):
        self.requests[index][2](reply)

    def call_later(self, seconds, callback):
        timer = [self.time + seconds, callback, False]
        self.timers.append(timer)
        return lambda: timer.__setitem__(2, True)

    def advance(self, seconds):
        self.time += seconds
        for timer in list(self.timers):
            if not timer[2] and timer[0] <= self.time:
                timer[2] = True
                timer[1]()

    def pending_timers(self):
        return [t for t in self.timers if not t[2]]

    def message(self, output):
        return output

    def publish(self, topic, message):
        self.published.append((topic, message))

    def outputs(self, kind=None):
        return [m for _, m in self.published if kind is None or isinstance(m, kind)]


class FakeWriter:
    def __init__(self, path, storage, bags):
        self.path, self.storage, self.bags = path, storage, bags
        self.messages, self.state = [], "new"
        self.fail_write = self.fail_close = False

    def open(self):
        self.state = "open"
        self.bags.append(self)
        return self

    def write(self, topic, msgtype, data, timestamp_ns):
        if self.fail_write:
            raise OSError("disk full")
        self.messages.append((topic, msgtype, data, timestamp_ns))

    def close(self):
        if self.fail_close:
            raise OSError("read-only file system")
        self.state = "closed"
        return self.path

    def abort(self):
        self.state = "aborted"

    @property
    def topics(self):
        return [m[0] for m in self.messages]


class FakeLog:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(("info", text))

    def warning(self, text):
        self.lines.append(("warning", text))

    def error(self, text):
        self.lines.append(("error", text))

    def text(self, level=None):
        return [t for lv, t in self.lines if level is None or lv == level]


class Rig:
    """A DaggerExpert with its fakes; the monotonic clock is the port's fake time."""

    def __init__(self, tmp_path, **settings):
        self.port, self.log, self.bags = FakePort(), FakeLog(), []
        settings.setdefault("bag_dir", str(tmp_path / "bags"))
        self.settings = ExpertSettings(**settings)
        self.wall = iter(range(10**12, 10**13, 1000))
        self.expert = DaggerExpert(
            self.settings, self.port, self.log, serialize=lambda msg: ("cdr", msg),
            writer_factory=lambda path, storage: FakeWriter(path, storage, self.bags),
            clock=lambda: self.port.time, wall_ns=lambda: next(self.wall))

    @property
    def bag(self):
        return self.bags[-1]

    def observe(self, ns, x=0.0, y=0.0):
        """The simulator's panorama and odometry of one moment."""
        self.expert.on_panorama(b"\x00\x01\x00\x00panorama", ns)
        self.expert.on_odometry(odometry(ns, x, y))

    def propose(self, ns, goal=None, stop=False, **kw):
        """The navigator's decision (its goal first when there is one, as it publishes)."""
        if goal is not None:
            self.expert.on_policy_goal(policy_goal(ns, *goal, **kw))
        self.expert.on_policy_stop(policy_stop(ns, stop))

    def start(self, episode_id="e1", ns=5 * S):
        self.expert.on_episode(episode(episode_id, ns))


def expert_label(x=1.0, y=2.0, stop=False, distance=3.5):
    return OracleReply(Action((x, y, 0.0), stop), distance)


# ---------------------------------------------------------------------------------- settings
def test_settings_are_validated_like_the_node_parameters(tmp_path):
    with pytest.raises(ValueError, match="alpha must be within"):
        Rig(tmp_path, alpha=1.5)
    with pytest.raises(ValueError, match="expert_only needs alpha 1"):
        Rig(tmp_path, alpha=0.5, expert_only=True)
    with pytest.raises(ValueError, match="storage must be mcap or sqlite3, got 'zip'"):
        Rig(tmp_path, storage="zip")
    rig = Rig(tmp_path, storage="sqlite3")
    assert (tmp_path / "bags").is_dir() and rig.expert.bag_dir == tmp_path / "bags"


def test_the_default_bag_dir_follows_difnav_data_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("DIFNAV_DATA_DIR", str(tmp_path))
    assert ExpertSettings().bag_dir == str(tmp_path / "bags")


# ---------------------------------------------------------------------------------- pairing
def test_a_decision_waits_for_its_goal_and_for_the_odometry_of_the_latest_panorama(tmp_path):
    rig = Rig(tmp_path)
    rig.start()
    rig.observe(6 * S)
    rig.expert.on_policy_stop(policy_stop(7 * S, stop=False))
    assert not rig.port.requests, "a goal (stop false) is still to come"
    rig.expert.on_policy_goal(policy_goal(8 * S, 0.4, 0.2))  # another decision's goal
    assert not rig.port.requests
    rig.expert.on_policy_goal(policy_goal(7 * S, 0.4, 0.2))
    assert len(rig.port.requests) == 1
    rig.port.answer(expert_label())

    rig.expert.on_panorama(b"\x00\x01\x00\x00pano", 10 * S)
    rig.expert.on_odometry(odometry(9 * S))  # older than the panorama
    rig.propose(11 * S, goal=(0.4, 0.2))
    assert len(rig.port.requests) == 1, "the panorama's odometry is not in yet"
    rig.expert.on_odometry(odometry(10 * S, x=0.1))
    assert len(rig.port.requests) == 2
    pose, radius, _ = rig.port.requests[1]
    assert pose.position.x == 0.1 and radius == 0.5
    rig.expert.on_odometry(odometry(10 * S, x=0.1))
    rig.expert.on_policy_stop(policy_stop(11 * S))  # the same decision's stop again
    assert len(rig.port.requests) == 2, "a decision is asked about once"


def test_a_policy_stop_needs_no_goal_and_proposes_the_current_position(tmp_path):
    rig = Rig(tmp_path, alpha=0.0)
    rig.start()
    rig.observe(6 * S, x=1.5, y=-2.0)
    rig.propose(7 * S, stop=True)
    rig.port.answer(expert_label())
    decision, = rig.port.outputs(DecisionOutput)
    assert decision.policy == Action((1.5, -2.0, 0.0), True)
    stop, = rig.port.outputs(StopOutput)
    assert (stop.predicted_distance, stop.threshold) == (0.7, 0.3)
    assert not rig.port.outputs(GoalOutput)


def test_a_decision_before_any_episode_is_ignored(tmp_path):
    rig = Rig(tmp_path)
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    assert "policy decision before any episode: ignored" in rig.log.text("warning")
    assert not rig.port.requests and not rig.expert.pending
    rig.start()
    rig.observe(8 * S)
    assert not rig.port.requests


# ---------------------------------------------------------------------------------- mixing
def test_alpha_one_executes_the_expert_facing_its_waypoint(tmp_path):
    rig = Rig(tmp_path, alpha=1.0)
    rig.start()
    rig.observe(6 * S, x=1.0, y=1.0)
    rig.propose(7 * S, goal=(3.0, 1.0))
    rig.port.answer(expert_label(x=1.0, y=2.0, distance=4.25))
    decision, goal = rig.port.outputs()
    assert isinstance(decision, DecisionOutput) and isinstance(goal, GoalOutput)
    assert decision.step == 0 and decision.frame_id == "odom"
    assert decision.mixed.expert_executed and decision.mixed.label_valid
    assert decision.policy == Action((3.0, 1.0, 0.0), False)
    assert decision.expert == Action((1.0, 2.0, 0.0), False)
    assert decision.expert_geodesic_distance == 4.25 and decision.policy_predicted_distance == 0.7
    assert decision.agent_pose.position.x == 1.0
    assert goal.waypoint == (1.0, 2.0, 0.0) and goal.stamp == decision.stamp
    quarter = math.pi / 4  # facing +y: yaw 90 degrees
    assert goal.orientation == pytest.approx((0.0, 0.0, math.sin(quarter), math.cos(quarter)))


def test_alpha_zero_executes_the_policy_goal_as_it_was_sent(tmp_path):
    rig = Rig(tmp_path, alpha=0.0)
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(0.0, 0.0), orientation=(0.0, 0.0, 1.0, 0.0))  # a turn in place
    rig.port.answer(expert_label())
    decision, goal = rig.port.outputs()
    assert decision.mixed.label_valid and not decision.mixed.expert_executed
    assert goal.waypoint == (0.0, 0.0, 0.0) and goal.orientation == (0.0, 0.0, 1.0, 0.0)


def test_an_expert_stop_is_executed_as_a_stop_with_the_policy_scores(tmp_path):
    rig = Rig(tmp_path, alpha=1.0)
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    rig.port.answer(expert_label(stop=True))
    decision, stop = rig.port.outputs()
    assert decision.mixed.executed.stop and isinstance(stop, StopOutput)
    assert (stop.predicted_distance, stop.threshold) == (0.7, 0.3)
    assert rig.expert.waiting_since is None, "the watchdog waits only after a goal"


def test_steps_count_the_decisions_of_an_episode_and_restart_with_the_next(tmp_path):
    rig = Rig(tmp_path, alpha=0.5, seed=3)
    rig.start()
    for k in range(3):
        rig.observe((6 + 2 * k) * S)
        rig.propose((7 + 2 * k) * S, goal=(1.0, k))
        rig.port.answer(expert_label())
    assert [d.step for d in rig.port.outputs(DecisionOutput)] == [0, 1, 2]
    rig.start("e2", 20 * S)
    rig.observe(21 * S)
    rig.propose(22 * S, goal=(1.0, 0.0))
    rig.port.answer(expert_label())
    assert rig.port.outputs(DecisionOutput)[-1].step == 0
    assert rig.expert.mixer.decisions == 4


# ---------------------------------------------------------------------------------- oracle
def test_no_oracle_runs_the_policy_with_the_label_missing(tmp_path):
    rig = Rig(tmp_path, alpha=1.0)
    rig.port.ready = False
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    assert "oracle not available: label missing, policy action runs" in rig.log.text("warning")
    decision, goal = rig.port.outputs()
    assert not decision.mixed.label_valid and decision.expert is None
    assert goal.waypoint == (1.0, 0.0, 0.0) and not rig.port.requests


def test_an_oracle_failure_runs_the_policy_and_says_why(tmp_path):
    rig = Rig(tmp_path, alpha=1.0)
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    rig.port.answer(OracleReply(None, failure="no episode running"))
    assert "oracle failed (no episode running): label missing, policy action runs" in \
        rig.log.text("warning")
    decision, = rig.port.outputs(DecisionOutput)
    assert not decision.mixed.label_valid and decision.mixed.executed == decision.policy
    assert not rig.port.pending_timers(), "the answer cancels the timeout"


def test_an_oracle_timeout_runs_the_policy_and_a_late_answer_is_ignored(tmp_path):
    rig = Rig(tmp_path, alpha=1.0, oracle_timeout=2.0)
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    rig.port.advance(1.9)
    assert not rig.port.outputs()
    rig.port.advance(0.2)
    assert "oracle timed out: label marked missing, policy action runs" in rig.log.text("warning")
    decision, goal = rig.port.outputs()
    assert not decision.mixed.label_valid and goal.waypoint == (1.0, 0.0, 0.0)
    rig.port.answer(expert_label())
    assert len(rig.port.outputs()) == 2


def test_the_oracle_settings_are_read_at_every_request(tmp_path):
    rig = Rig(tmp_path)
    rig.start()
    rig.settings.oracle_radius, rig.settings.oracle_timeout = 0.75, 1.0
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    assert rig.port.requests[0][1] == 0.75 and rig.port.timers[0][0] == 1.0


def test_a_new_episode_drops_the_decisions_in_flight(tmp_path):
    rig = Rig(tmp_path)
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    rig.start("e2", 10 * S)
    assert not rig.expert.pending and not rig.port.pending_timers()
    rig.port.answer(expert_label())
    assert not rig.port.outputs(), "the answer for the previous episode executes nothing"


# ---------------------------------------------------------------------------------- watchdog
def test_the_watchdog_closes_the_bag_when_no_panorama_follows_a_goal(tmp_path):
    rig = Rig(tmp_path, alpha=1.0, watchdog=30.0)
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    rig.port.answer(expert_label())
    rig.port.advance(30.0)
    rig.expert.check_watchdog()
    assert rig.bag.state == "open"
    rig.port.advance(0.5)
    rig.expert.check_watchdog()
    assert "no panorama 30 s after the executed action: simulator lost; closing the episode bag" \
        in rig.log.text("error")
    assert rig.bag.state == "closed" and "closed (simulator lost)" in rig.log.text("info")[-1]
    rig.port.advance(60.0)
    rig.expert.check_watchdog()
    assert len(rig.log.text("error")) == 1


def test_a_panorama_after_the_goal_keeps_the_watchdog_quiet(tmp_path):
    rig = Rig(tmp_path, watchdog=2.0)
    rig.start()
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    rig.port.answer(expert_label())
    rig.port.advance(1.0)
    rig.observe(8 * S)
    rig.port.advance(5.0)
    rig.expert.check_watchdog()
    assert rig.bag.state == "open" and not rig.log.text("error")


# ---------------------------------------------------------------------------------- recording
def test_an_episode_is_recorded_from_episode_to_result_as_one_bag(tmp_path):
    rig = Rig(tmp_path, alpha=1.0)
    rig.expert.on_instruction(NS(data="before the episode"))  # no bag yet: not recorded
    rig.start("e7", 5 * S)
    rig.expert.on_episode(episode("e7", 5 * S))  # the same /episode again: ignored
    rig.expert.on_instruction(NS(data="walk to the kitchen"))
    rig.observe(6 * S)
    rig.propose(7 * S, goal=(1.0, 0.0))
    rig.port.answer(expert_label())
    rig.observe(8 * S)
    rig.propose(9 * S, stop=True)
    rig.port.answer(expert_label(stop=True))
    rig.expert.on_result(result("other"))  # not this node's episode
    rig.expert.on_result(result("e7", "stop"))
    assert len(rig.bags) == 1
    bag = rig.bag
    assert bag.path.parent == tmp_path / "bags" and bag.path.name.startswith("train_e7_")
    assert bag.topics == [
        "/episode", "/instruction", "/panorama", "/odom", "/policy/waypoint_goal", "/policy/stop",
        "/dagger/decision", "/waypoint_goal", "/panorama", "/odom", "/policy/stop",
        "/dagger/decision", "/stop", "/episode_result"]
    types = dict((topic, msgtype) for topic, msgtype, _, _ in bag.messages)
    assert types["/dagger/decision"] == "difnav_msgs/msg/DaggerDecision"
    assert types["/waypoint_goal"] == "geometry_msgs/msg/PoseStamped"
    # raw panoramas as received; everything else through serialize()
    data = [d for _, _, d, _ in bag.messages]
    assert data[2] == b"\x00\x01\x00\x00panorama" and data[0][0] == "cdr"
    assert [ts for *_, ts in bag.messages] == sorted(ts for *_, ts in bag.messages)
    assert bag.state == "closed"
    assert rig.log.text("info")[-1] == (f"bag {bag.path} closed (episode ended: stop); expert "
                                        "fraction so far 1.00")
    assert [topic for topic, _ in rig.port.published] == [
        "/dagger/decision", "/waypoint_goal", "/dagger/decision", "/stop"]
    rig.expert.on_result(result("e7", "stop"))  # a second result of the same episode
    assert rig.expert.recorder.bags_written == 1


def test_the_next_episode_closes_the_previous_bag_and_shutdown_closes_the_last(tmp_path):
    rig = Rig(tmp_path)
    rig.start("e1")
    rig.expert.on_episode(NS(header=header(10 * S), episode_id="e2", split=""))
    first, second = rig.bags
    assert first.state == "closed" and "closed (next episode started)" in rig.log.text("info")[0]
    assert second.path.name.startswith("episode_e2_"), "no split: 'episode'"
    rig.expert.close_bag("shutdown")
    assert second.state == "closed" and "closed (shutdown)" in rig.log.text("info")[-1]
    rig.expert.close_bag("shutdown")
    assert rig.expert.recorder.bags_written == 2


def test_a_write_error_stops_recording_this_episode_only(tmp_path):
    rig = Rig(tmp_path)
    rig.start("e1")
    rig.bag.fail_write = True
    rig.observe(6 * S)
    assert rig.bag.state == "aborted"
    assert rig.log.text("error") == [f"cannot write bag {rig.bag.path}: disk full; recording stops "
                                     "for this episode (earlier bags are complete and intact)"]
    rig.observe(7 * S)  # nothing more is written, nothing more is said
    assert len(rig.log.text("error")) == 1
    rig.start("e2", 10 * S)
    rig.observe(11 * S)
    assert rig.bag.topics == ["/episode", "/panorama", "/odom"]


def test_a_bag_that_cannot_be_created_or_closed_is_an_error_not_an_exception(tmp_path):
    log = FakeLog()

    def refuse(path, storage):
        raise FileExistsError(f"episode bag {path} exists already")

    recorder = EpisodeRecorder(tmp_path, "mcap", serialize=lambda m: m, log=log,
                               writer_factory=refuse,
                               topic_types={"/odom": "nav_msgs/msg/Odometry"})
    recorder.open("x")
    recorder.record("/odom", b"\x00\x01\x00\x00")
    assert log.text("error") == [f"cannot create a bag in {tmp_path}: episode bag {tmp_path / 'x'} "
                                 "exists already"]
    rig = Rig(tmp_path)
    rig.start()
    rig.bag.fail_close = True
    rig.expert.close_bag("shutdown")
    assert rig.log.text("error") == ["cannot close bag: read-only file system"]
    assert rig.expert.recorder.writer is None and rig.expert.recorder.bags_written == 0


def test_bag_names_hold_split_episode_time_and_process():
    import os
    import re

    name = bag_name(NS(split="val_seen", episode_id="42"))
    assert re.fullmatch(rf"val_seen_42_\d{{8}}-\d{{6}}_{os.getpid()}", name)


# ---------------------------------------------------------------------------------- expert only
def test_expert_only_acts_on_every_panorama_of_an_episode(tmp_path):
    rig = Rig(tmp_path, alpha=1.0, expert_only=True)
    rig.observe(4 * S)  # no episode yet: nothing to act on
    assert not rig.port.requests
    rig.start()
    rig.observe(6 * S, x=0.5)
    assert len(rig.port.requests) == 1
    rig.port.answer(expert_label(x=1.0, y=0.0))
    decision, goal = rig.port.outputs()
    assert decision.policy == Action((0.5, 0.0, 0.0), False)
    assert math.isnan(decision.policy_predicted_distance)
    assert decision.mixed.expert_executed and goal.waypoint == (1.0, 0.0, 0.0)
    assert "/policy/stop" not in rig.bag.topics, "the stand-in proposal is not recorded"
    rig.expert.on_result(result())
    rig.observe(8 * S)
    assert len(rig.port.requests) == 1, "the episode is over"


def test_expert_only_acts_on_a_first_panorama_that_came_before_the_episode(tmp_path):
    rig = Rig(tmp_path, alpha=1.0, expert_only=True)
    rig.observe(5 * S)
    rig.start("e1", 5 * S)
    assert len(rig.port.requests) == 1
    rig.start("e2", 9 * S)  # a panorama older than this episode: wait for its own
    assert len(rig.port.requests) == 1


def test_a_republished_observation_is_recorded_and_acted_on_once(tmp_path):
    """The lock-step simulator re-publishes its observation (the same stamp) while it waits for
    a goal: the bag gets it once, and expert_only acts on it once."""
    rig = Rig(tmp_path, alpha=1.0, expert_only=True)
    rig.start(ns=5 * S)
    rig.observe(6 * S)
    asked = len(rig.port.requests)
    assert asked == 1
    rig.observe(6 * S)
    rig.observe(6 * S)
    assert rig.bag.topics.count("/panorama") == 1 and rig.bag.topics.count("/odom") == 1
    assert len(rig.port.requests) == asked
    rig.observe(7 * S, x=0.5)
    assert rig.bag.topics.count("/panorama") == 2 and rig.bag.topics.count("/odom") == 2
