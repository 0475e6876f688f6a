"""run_node stops on SIGINT and SIGTERM after the running callback, with a context that is still
valid for it and for the cleanup (rclpy's own handlers invalidate it at once: "Failed to
publish: publisher's context is invalid")."""

import os
import signal
import time

import pytest
from rclpy.node import Node
from std_msgs.msg import String

from difnav_policy.nodes.outputs import run_node


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_a_callback_lets_it_and_the_cleanup_publish(signum):
    published = []
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    class Busy(Node):
        def __init__(self):
            super().__init__("run_node_test")
            self.pub = self.create_publisher(String, "run_node_test", 10)
            self.timer = self.create_timer(0.05, self.work)

        def work(self):
            self.destroy_timer(self.timer)
            os.kill(os.getpid(), signum)
            time.sleep(0.3)  # a decision or a render: the signal arrives meanwhile
            self.pub.publish(String(data="callback"))
            published.append("callback")

    def cleanup(node):
        node.pub.publish(String(data="cleanup"))
        published.append("cleanup")

    assert run_node(Busy, "test", on_exit=cleanup) == 0
    assert published == ["callback", "cleanup"]
    assert {s: signal.getsignal(s) for s in before} == before, "the handlers are restored"


def test_a_signal_during_startup_exits_0():
    def slow_start():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
        raise AssertionError("startup goes on after the signal")

    assert run_node(slow_start, "test") == 0
