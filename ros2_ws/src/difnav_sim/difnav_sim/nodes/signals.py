"""SIGINT and SIGTERM of a node process (the simulator and every difnav_policy node), handled
here rather than by rclpy.

rclpy's handlers shut the context down at once from another thread, so a
callback that is publishing then dies with "publisher's context is invalid" (a traceback, exit
status 1) and the final EpisodeResult of a running episode cannot be published. Here a signal
during startup stops it at once, one while spinning lets the running callback finish and the
cleanup run with a valid context, and a second one acts as if this handler were not there.
rclpy.init must get SignalHandlerOptions.NO.
"""

import signal

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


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
