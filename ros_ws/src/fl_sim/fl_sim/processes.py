"""Start and stop node executables as separate processes, the way ``ros2 run`` resolves them.

Used by the orchestrator (``scripts/fl_graph``) and by the integration tests, so both exercise
the installed executables at ``<prefix>/lib/<package>/<executable>``.
"""

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Collection, Dict, List, Optional, Sequence

from ament_index_python.packages import get_package_prefix

from fl_learning.stop_request import STACK_DUMP_SIGNAL

#: Seconds a process that did not stop gets to write its stacks before it is killed.
STACK_DUMP_WAIT = 1.0


def executable_path(package: str, executable: str) -> Path:
    """Path ``ros2 run <package> <executable>`` would run: ``<prefix>/lib/<package>/<exe>``."""
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{package}/{executable}: no executable at {path}')
    return path


def ros_arguments(parameters: Optional[Dict[str, object]] = None,
                  params_files: Sequence[Path] = (), node_name: Optional[str] = None,
                  log_level: Optional[str] = None) -> List[str]:
    """``--ros-args`` command-line tail for parameters, parameter files and a node rename."""
    args = ['--ros-args']
    if node_name:
        args += ['-r', f'__node:={node_name}']
    for path in params_files:
        args += ['--params-file', str(path)]
    for name, value in (parameters or {}).items():
        args += ['-p', f'{name}:={_parameter_literal(value)}']
    if log_level:
        args += ['--log-level', log_level]
    return args


def _parameter_literal(value: object) -> str:
    """YAML literal for ``-p name:=value`` (bools lower case, lists in brackets)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_parameter_literal(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


def realtime_permitted() -> bool:
    """Whether this process may start others at a real-time priority (SCHED_FIFO): tried on
    itself, then put back as it was."""
    policy, parameters = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except OSError:
        return False
    os.sched_setscheduler(0, policy, parameters)
    return True


@dataclass
class NodeProcess:
    """One node executable running as its own process, its output captured in ``log_path``;
    on the CPUs ``cpus`` and, where the system permits, at the real-time priority ``priority``
    (SCHED_FIFO, 1-99) if given, or else at ``niceness`` if given, as ``taskset``, ``chrt`` and
    ``nice`` would start it: every thread it makes inherits them. Whether the priority took:
    :meth:`realtime`."""

    package: str
    executable: str
    log_path: Path
    arguments: List[str] = field(default_factory=list)
    env: Optional[Dict[str, str]] = None
    cpus: Optional[Collection[int]] = None
    priority: Optional[int] = None
    niceness: Optional[int] = None
    popen: Optional[subprocess.Popen] = None

    @property
    def label(self) -> str:
        return f'{self.package}/{self.executable}'

    def start(self) -> 'NodeProcess':
        command = [str(executable_path(self.package, self.executable)), *self.arguments]
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(self.log_path, 'wb')
        self.popen = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, env=self.env,
                                      start_new_session=True, preexec_fn=self._schedule)
        log.close()
        return self

    def _schedule(self) -> None:
        """In the child, before it runs the executable: only system calls (no locks taken)."""
        if self.cpus is not None:
            os.sched_setaffinity(0, self.cpus)
        if self.priority is not None:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
            except OSError:   # not permitted here: the default policy (realtime() says so)
                pass
        elif self.niceness is not None:
            os.nice(self.niceness)

    def realtime(self) -> bool:
        """The process runs at a real-time priority (it was asked for one and got it)."""
        try:
            return self.alive() and os.sched_getscheduler(self.popen.pid) == os.SCHED_FIFO
        except OSError:
            return False

    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    @property
    def returncode(self) -> Optional[int]:
        return None if self.popen is None else self.popen.poll()

    def log(self) -> str:
        return self.log_path.read_text(errors='replace') if self.log_path.exists() else ''

    def wait_for_log(self, text: str, timeout: float) -> bool:
        """Wait until ``text`` appears in the process output; False on timeout or exit."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return True
            if not self.alive():
                return text in self.log()
            time.sleep(0.02)
        return False

    def cpu_seconds(self) -> float:
        """CPU time [s] used so far by the process and its live children (e.g. worker processes)."""
        if not self.alive():
            return 0.0
        return sum(_cpu_seconds(pid) for pid in [self.popen.pid, *child_pids(self.popen.pid)])

    def stop(self, timeout: float = 5.0, sig: int = signal.SIGINT) -> Optional[int]:
        """Send ``sig`` and wait; after ``timeout``, have the process write its threads' stacks
        to its log (:data:`fl_learning.stop_request.STACK_DUMP_SIGNAL`), then SIGKILL it.
        Returns the exit code."""
        self.send_signal(sig)
        return self.wait_stopped(timeout)

    def send_signal(self, sig: int = signal.SIGINT) -> None:
        """Send ``sig`` if the process runs."""
        if self.popen is not None and self.popen.poll() is None:
            self.popen.send_signal(sig)

    def wait_stopped(self, timeout: float) -> Optional[int]:
        """Wait for the exit :meth:`send_signal` asked for; after ``timeout`` as :meth:`stop`."""
        if self.popen is None:
            return None
        if self.popen.poll() is None:
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.send_signal(STACK_DUMP_SIGNAL)
                try:
                    self.popen.wait(STACK_DUMP_WAIT)
                except subprocess.TimeoutExpired:
                    pass
                self.popen.kill()
                self.popen.wait()
        return self.popen.returncode


def _cpu_seconds(pid: int) -> float:
    """utime + stime of ``pid`` from /proc [s] (0 if it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def child_pids(pid: int) -> List[int]:
    """Live child processes of ``pid`` (from /proc/<pid>/task/*/children)."""
    children = []
    for task in Path(f'/proc/{pid}/task').glob('*/children'):
        try:
            children += [int(c) for c in task.read_text().split()]
        except OSError:
            pass
    return children
