"""SIGINT and SIGTERM of a node process (the simulator and every difnav_policy node), handled
here rather than by rclpy.

rclpy's handlers shut the context down at once from another thread, so a
callback that is publishing then dies with "publisher's context is invalid" (a traceback, exit
status 1) and the final EpisodeResult of a running episode cannot be published. Here a signal
during startup stops it at once, one while spinning lets the running callback finish and the
cleanup run with a valid context, and a second one acts as if this handler were not there.
rclpy.init must get SignalHandlerOptions.NO; run_node does all of it for a node's main.
"""

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions


class StopSignals:
    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = None
        # A signal ignored from the start (SIGINT of a background job) stays ignored.
        self.previous = {s: signal.getsignal(s) for s in self.SIGNALS
                         if signal.getsignal(s) is not signal.SIG_IGN}
        self._install(self._interrupt)

    def _install(self, handler):
        for number in self.previous:
            signal.signal(number, handler)

    def _interrupt(self, number, frame):
        raise KeyboardInterrupt

    def _request(self, number, frame):
        self.received = number
        self.restore()

    def restore(self):
        for number, handler in self.previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)

    def spin(self, node, period: float = 0.1) -> None:
        """Spin until a signal or a shutdown of the context; waits at most `period` [s] at a
        time, since a Python signal handler only runs between the executor's waits."""
        self._install(self._request)
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        try:
            while self.received is None and executor.context.ok():
                executor.spin_once(timeout_sec=period)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            self.restore()
            executor.remove_node(node)


def run_node(factory, prog: str, startup_errors=(ValueError,), on_exit=None, argv=None) -> int:
    """A node process's main: rclpy.init, build the node (a startup error is one clear line and
    exit code 2), spin until SIGINT/SIGTERM, clean up (on_exit(node) may still publish: the
    context is valid unless something else shut it down); a stop by a signal exits 0."""
    rclpy.init(args=sys.argv if argv is None else argv, signal_handler_options=SignalHandlerOptions.NO)
    signals = StopSignals()
    try:
        node = factory()
    except startup_errors as error:
        signals.restore()
        print(f"{prog}: cannot start: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except KeyboardInterrupt:
        signals.restore()
        rclpy.try_shutdown()
        return 0
    try:
        signals.spin(node)
    finally:
        if on_exit is not None:
            on_exit(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
