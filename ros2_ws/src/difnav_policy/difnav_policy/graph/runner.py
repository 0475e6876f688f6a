"""Driving episodes through the ROS graph: /start_episode, then /instruction, until /episode_result.

Used by `evaluate` and by DAgger collection; the simulator and the navigator (and the expert)
are separate processes (graph.stack). Collects every decision's diffusion samples from
/candidate_waypoints for the plots. run_episodes runs a list of episodes once each, restarting a
dead simulator when asked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm


@dataclass
class EpisodeRun:
    episode_id: str
    scene_id: str
    scene_category: str
    instruction: str
    goal: np.ndarray
    reference_path: np.ndarray
    result: dict
    trajectory: np.ndarray
    samples: list = field(default_factory=list)
    wall_time_s: float = 0.0
    trajectory_id: str = ""


def _points(points) -> np.ndarray:
    return np.array([[p.x, p.y, p.z] for p in points], dtype=np.float64).reshape(-1, 3)


RESULT_FIELDS = ("end_reason", "success", "oracle_success", "trajectory_length",
                 "navigation_error", "spl", "ndtw", "sdtw", "collisions", "steps",
                 "rejected_goals", "clipped_goals")


class EpisodeRunner:
    """An rclpy node of the calling process. Call close() when done.

    domain_id None: the node joins the process's global rclpy context (initialised if needed,
    shut down by close()). A domain id: the node gets a context of its own on that ROS domain,
    with its own executor, so a stack on a private domain (Stack(private_domain=True)) is
    driven without meeting, or shutting down, anything else of the process or the machine."""

    def __init__(self, node_name: str = "difnav_episode_runner", domain_id: int | None = None):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import String
        from geometry_msgs.msg import PoseArray

        from difnav_msgs.msg import EpisodeResult
        from difnav_msgs.srv import StartEpisode
        from difnav_common.qos import COMMAND_QOS

        self.rclpy = rclpy
        self.context = None
        if domain_id is None:
            if not rclpy.ok():
                rclpy.init()
            self.node = Node(node_name)
            self.executor = None
        else:
            self.context = Context()
            rclpy.init(context=self.context, domain_id=int(domain_id),
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = Node(node_name, context=self.context)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        self.StartEpisode = StartEpisode
        self.start_client = self.node.create_client(StartEpisode, "start_episode")
        self.instruction_pub = self.node.create_publisher(String, "instruction", COMMAND_QOS)
        self.String = String
        self.results: list = []
        self.samples: list = []
        self.node.create_subscription(EpisodeResult, "episode_result", self.results.append,
                                      COMMAND_QOS)
        self.node.create_subscription(PoseArray, "candidate_waypoints",
                                      lambda m: self.samples.append(_points([p.position for p in m.poses])),
                                      COMMAND_QOS)

    def reconnect(self) -> None:
        """A fresh /start_episode client, after the simulator was restarted (a client that talked
        to the dead server may never get the new server's responses)."""
        self.node.destroy_client(self.start_client)
        self.start_client = self.node.create_client(self.StartEpisode, "start_episode")

    def spin_until(self, predicate, timeout: float, liveness=None) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            if liveness is not None:
                liveness()
            if self.executor is None:
                self.rclpy.spin_once(self.node, timeout_sec=0.05)
            else:
                self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def wait_ready(self, timeout: float = 120.0, liveness=None, navigator: bool = True) -> None:
        """Until the simulator serves /start_episode and something listens to /instruction; with
        navigator, until the navigator is up too (it is the one publishing candidate_waypoints),
        so that the first instruction is not lost while its checkpoint loads."""
        def ready():
            return (self.start_client.service_is_ready()
                    and self.instruction_pub.get_subscription_count() > 0
                    and (not navigator or self.node.count_publishers("candidate_waypoints") > 0))

        if not self.spin_until(ready, timeout, liveness):
            raise TimeoutError(
                f"stack not ready after {timeout:.0f} s: start_episode service "
                f"{'up' if self.start_client.service_is_ready() else 'missing'}, "
                f"{self.instruction_pub.get_subscription_count()} instruction subscriber(s), "
                f"{self.node.count_publishers('candidate_waypoints')} navigator(s)")

    def run(self, episode_id: str = "", split: str = "", timeout: float = 600.0,
            liveness=None) -> EpisodeRun:
        began = time.monotonic()
        self.results.clear()
        request = self.StartEpisode.Request(episode_id=str(episode_id), split=split)
        # A request sent before a (re)started simulator's service matched this client is lost
        # without an error, so an unanswered request is sent again.
        for _ in range(12):
            future = self.start_client.call_async(request)
            if self.spin_until(future.done, 5.0, liveness):
                break
            self.start_client.remove_pending_request(future)
        else:
            raise TimeoutError(f"start_episode {episode_id!r} got no answer in 60 s")
        response = future.result()
        if not response.success:
            raise RuntimeError(f"start_episode {episode_id!r} failed: {response.message}")
        info = response.episode
        self.samples.clear()
        self.instruction_pub.publish(self.String(data=info.instruction))
        def done():
            return any(r.episode_id == info.episode_id and r.end_reason != "new_episode"
                       for r in self.results)

        if not self.spin_until(done, timeout, liveness):
            raise TimeoutError(f"episode {info.episode_id} did not end within {timeout:.0f} s")
        result = next(r for r in self.results
                      if r.episode_id == info.episode_id and r.end_reason != "new_episode")
        return EpisodeRun(
            episode_id=info.episode_id, scene_id=info.scene_id,
            scene_category=info.scene_category, instruction=info.instruction,
            goal=np.array([info.goal.x, info.goal.y, info.goal.z]),
            reference_path=_points(info.reference_path),
            result={name: getattr(result, name) for name in RESULT_FIELDS},
            trajectory=_points(result.trajectory), samples=list(self.samples),
            wall_time_s=time.monotonic() - began, trajectory_id=info.trajectory_id)

    def close(self) -> None:
        if self.executor is not None:
            self.executor.remove_node(self.node)
            self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self.context is None:
            self.rclpy.try_shutdown()
        else:
            self.context.try_shutdown()


def run_episodes(stack, episodes, split: str, timeout: float, progress: str,
                 restart_simulator=None, navigator: bool = True):
    """Runs each episode once through the graph of stack (a graph.stack.Stack); a dead simulator
    is restarted (and the episode retried once) when restart_simulator is given. Returns the
    EpisodeRuns and the failures ({"episode_id", "error"})."""
    runner = EpisodeRunner(f"difnav_runner_{int(time.time() * 1000) % 100000}",
                           domain_id=getattr(stack, "domain_id", None))
    runs, failures = [], []
    try:
        runner.wait_ready(timeout=180.0, liveness=stack.check, navigator=navigator)
        for episode in tqdm(episodes, desc=progress, unit="episode"):
            for attempt in range(2):
                try:
                    runs.append(runner.run(episode.episode_id, split, timeout=timeout,
                                           liveness=stack.check))
                    break
                except (RuntimeError, TimeoutError) as error:
                    if attempt == 0 and restart_simulator is not None:
                        tqdm.write(f"episode {episode.episode_id}: {error}; restarting the simulator")
                        restart_simulator()
                        runner.reconnect()
                        runner.wait_ready(timeout=180.0, liveness=stack.check,
                                          navigator=navigator)
                        continue
                    failures.append({"episode_id": episode.episode_id, "error": str(error)})
                    tqdm.write(f"episode {episode.episode_id} failed: {error}")
                    break
    finally:
        runner.close()
    return runs, failures
