"""Starting the stack's nodes as separate ROS processes (simulator, navigator, dagger_expert).

Executables are resolved exactly as `ros2 run` does (ament index prefix + lib/PKG/EXE), so this
works on a full ROS install and on the wheels-only setup alike. Each process gets its own
process group and log file and is stopped with SIGTERM (Fast DDS cleans up /dev/shm then).

A process in its own session is also in its own kernel autogroup, which the caller's nice value
does not reach: on a shared machine set DIFNAV_AUTOGROUP_NICE (or Stack(autogroup_nice=N)) and
every started process's autogroup gets that nice value (Linux; ignored where unavailable).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path


def executable_path(package: str, executable: str) -> Path:
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    if not path.exists():
        raise FileNotFoundError(f"no executable '{executable}' in package '{package}' ({path})")
    return path


def ros_args(params: dict | None = None, remaps: dict | None = None) -> list[str]:
    args = ["--ros-args"]
    for name, value in (params or {}).items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        args += ["-p", f"{name}:={value}"]
    for src, dst in (remaps or {}).items():
        args += ["-r", f"{src}:={dst}"]
    return args


def params_file_args(path: Path) -> list[str]:
    """A params file for Stack.start's extra_args (its own --ros-args block)."""
    return ["--ros-args", "--params-file", str(path), "--"]


def config_file(package: str, name: str) -> Path:
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory(package)) / "config" / name
    if not path.exists():
        raise FileNotFoundError(f"no params file {name} in {package}'s share/config ({path})")
    return path


def env_autogroup_nice() -> int | None:
    value = os.environ.get("DIFNAV_AUTOGROUP_NICE", "").strip()
    if not value:
        return None
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"DIFNAV_AUTOGROUP_NICE must be an integer, got {value!r}") from None


def set_autogroup_nice(pid: int, nice: int) -> bool:
    """Writes nice into /proc/<pid>/autogroup (the scheduling weight of the process's session
    autogroup); False where that is not possible (no autogroups, not Linux, no permission)."""
    try:
        Path(f"/proc/{pid}/autogroup").write_text(f"{int(nice)}\n")
        return True
    except OSError:
        return False


def rss_mb(pid: int) -> float:
    """Resident memory of a process [MB] (VmRSS of /proc/<pid>/status); NaN when unreadable."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return float("nan")


@dataclass
class ManagedProcess:
    name: str
    command: list[str]
    log_path: Path
    process: subprocess.Popen | None = None
    restarts: int = 0
    env: dict | None = None  # overrides of the environment (None as a value: unset)
    autogroup_nice: int | None = None
    _log: object = field(default=None, repr=False)

    def start(self) -> "ManagedProcess":
        self._log = open(self.log_path, "a")
        env = os.environ.copy()
        for name, value in (self.env or {}).items():
            if value is None:
                env.pop(name, None)
            else:
                env[name] = str(value)
        self.process = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT,
                                        start_new_session=True, env=env)
        if self.autogroup_nice is not None:
            set_autogroup_nice(self.process.pid, self.autogroup_nice)
        return self

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def stop(self, timeout: float = 10.0) -> None:
        if self.process is None:
            return
        if self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGTERM)
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
            except ProcessLookupError:
                pass
        if self._log:
            self._log.close()
            self._log = None

    def restart(self) -> None:
        self.stop()
        self.restarts += 1
        self.start()

    def tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


def private_domain_id(current: str | None = None, pid: int | None = None) -> int:
    """A ROS domain id (1-100) other than the current ROS_DOMAIN_ID, drawn from the process id:
    a batch job's own graph, which nodes of other runs on the machine never meet."""
    current = os.environ.get("ROS_DOMAIN_ID", "0") if current is None else current
    try:
        taken = int(current)
    except ValueError:
        taken = 0
    value = (os.getpid() if pid is None else pid) % 100 + 1
    return value % 100 + 1 if value == taken else value


class Stack:
    """A set of managed processes, stopped together (use as a context manager).

    private_domain: start every process on a ROS domain of its own (private_domain_id, in
    `domain_id`); graph.runner's EpisodeRunner then joins it. For batch jobs such as DAgger
    collection: a simulator or navigator left over from another run on the same machine and
    domain cannot answer this stack's requests, and this stack cannot disturb it."""

    def __init__(self, log_dir: Path, autogroup_nice: int | None = None, private_domain: bool = False):
        """autogroup_nice: see the module docstring (default: DIFNAV_AUTOGROUP_NICE, else none)."""
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.processes: dict[str, ManagedProcess] = {}
        self.autogroup_nice = env_autogroup_nice() if autogroup_nice is None else autogroup_nice
        self.domain_id = private_domain_id() if private_domain else None

    def start(self, name: str, package: str, executable: str, params=None, remaps=None,
              extra_args=(), env=None) -> ManagedProcess:
        """extra_args go before the parameters (e.g. another `--ros-args --log-level ... --`
        block); env: overrides of the process's environment (None as a value unsets)."""
        command = [str(executable_path(package, executable)), *extra_args,
                   *ros_args(params, remaps)]
        return self.start_command(name, command, env=env)

    def start_command(self, name: str, command: list[str], env=None) -> ManagedProcess:
        """Any command (e.g. a `python -m` helper) as a managed process of this stack."""
        if self.domain_id is not None:
            env = {**(env or {}), "ROS_DOMAIN_ID": str(self.domain_id)}
        process = ManagedProcess(name, [str(c) for c in command], self.log_dir / f"{name}.log",
                                 env=env, autogroup_nice=self.autogroup_nice).start()
        self.processes[name] = process
        return process

    def check(self) -> None:
        for process in self.processes.values():
            if not process.alive():
                raise RuntimeError(f"process '{process.name}' exited "
                                   f"(code {process.process.returncode}); last lines of "
                                   f"{process.log_path}:\n{process.tail()}")

    def stop(self) -> None:
        for process in reversed(list(self.processes.values())):
            process.stop()

    def __enter__(self) -> "Stack":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_for(predicate, timeout: float, interval: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()
