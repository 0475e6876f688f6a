"""run_node stops on SIGINT and SIGTERM after the running callback, with a context that is still
valid for it and for the cleanup (rclpy's own handlers invalidate it at once: "Failed to
publish: publisher's context is invalid")."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from difnav_common.signals import run_node


# The scenario runs in its own process, which can be timed out. It starts with SIGINT's default
# handler: a test run started as a background job inherits SIGINT ignored, and run_node keeps
# an ignored SIGINT ignored (by design: Ctrl-C is not meant for background jobs), so the SIGINT
# case then never stopped (the hang that was once taken for a timer starved by load).
SIGNAL_DURING_CALLBACK = """
import json, os, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
from rclpy.node import Node
from std_msgs.msg import String
from difnav_common.signals import run_node

signum = int(sys.argv[1])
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

code = run_node(Busy, "test", on_exit=cleanup)
restored = {s: signal.getsignal(s) for s in before} == before
print(json.dumps({"code": code, "published": published, "restored": restored}))
"""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_a_callback_lets_it_and_the_cleanup_publish(signum):
    for attempt in range(3):
        try:
            run = subprocess.run([sys.executable, "-c", SIGNAL_DURING_CALLBACK, str(int(signum))],
                                 capture_output=True, text=True, timeout=60)
            break
        except subprocess.TimeoutExpired:
            continue
    else:
        pytest.fail("the node did not stop on the signal in 3 tries of 60 s")
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["code"] == 0
    assert result["published"] == ["callback", "cleanup"]
    assert result["restored"], "the handlers are restored"


def test_an_ignored_sigint_stays_ignored_and_sigterm_still_stops():
    """A background job's SIGINT is ignored from the start; run_node leaves it so."""
    script = SIGNAL_DURING_CALLBACK.replace(
        "signal.signal(signal.SIGINT, signal.default_int_handler)",
        "signal.signal(signal.SIGINT, signal.SIG_IGN)").replace(
        "os.kill(os.getpid(), signum)", "os.kill(os.getpid(), signal.SIGINT); os.kill(os.getpid(), signal.SIGTERM)")
    run = subprocess.run([sys.executable, "-c", script, str(int(signal.SIGINT))],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["code"] == 0 and result["published"] == ["callback", "cleanup"]
    assert result["restored"], "SIGINT is left ignored, SIGTERM restored"


def test_a_signal_during_startup_exits_0():
    def slow_start():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
        raise AssertionError("startup goes on after the signal")

    assert run_node(slow_start, "test") == 0
