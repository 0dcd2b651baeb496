"""The process hyperparameter fits run in: one spawned worker that stops at once when asked.

Not :class:`concurrent.futures.ProcessPoolExecutor`: a manager thread reads that pool's results,
and the interpreter joins it at exit. A fit's result carries the rebuilt model (MBs at the
controller's capacity), and the pool's result pipe is also held open by the parent. A worker
stopped while it writes a result therefore leaves that thread waiting for the rest of the
message for ever, and the controller never exits. The graph tests caught this.

The worker runs at the lowest priority by default (nice 19): a fit is background work, and on a
machine whose cores run the 1 kHz loop at the default policy it must take only the time the loop
leaves. Where the loop and the planner run at real-time priorities (fl_sim.graph, realtime) no
niceness can take time from them, and nice 19 would leave a fit only the crumbs of the other
background work (the learner's updates): ``niceness`` 0 puts it level with them or, as fl_graph
runs the learner (niceness 5), above them. ``cpus`` lets it run on other cores than its parent
(whose process may be pinned to one).

Here a daemon thread carries each call to the worker and its result back over a socket pair that
only the worker holds the other end of. A dead worker is an end of file for the thread, never a
wait, and nothing waits for the thread at exit. Stopping sends SIGTERM, then SIGKILL to a worker
still alive ``timeout`` s later. A call whose worker died fails with :class:`WorkerDied`, and the
next call starts a new worker.
"""

import contextlib
import ctypes
import multiprocessing
import os
import queue
import signal
import sys
import threading
from concurrent.futures import Executor, Future
from multiprocessing.connection import Connection
from typing import Collection, Optional

_PR_SET_PDEATHSIG = 1
NICE = 19   # the worker's default niceness: the lowest priority


class WorkerDied(RuntimeError):
    """The worker process ended before it returned the result of a call."""


def _die_with_parent() -> None:
    """On Linux, get SIGTERM when the parent ends, however it ends: a fit in progress would
    otherwise keep an orphan computing for seconds."""
    if sys.platform.startswith('linux'):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def _serve(connection: Connection, cpus: Optional[Collection[int]], niceness: int) -> None:
    """Worker loop: run each call received, send back ``(True, result)`` or ``(False, error)``.

    SIGINT is ignored (a terminal's Ctrl-C reaches the whole process group): the parent decides
    when the worker stops.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    with contextlib.suppress(PermissionError):   # below its parent's: privileged
        os.setpriority(os.PRIO_PROCESS, 0, niceness)
    if cpus:
        with contextlib.suppress(OSError):   # not all of them allowed here: the parent's then
            os.sched_setaffinity(0, cpus)
    while True:
        try:
            function, args, kwargs = connection.recv()
        except EOFError:
            return
        try:
            reply = (True, function(*args, **kwargs))
        except Exception as error:
            reply = (False, error)
        try:
            connection.send(reply)      # pickles whole before it writes: a failure writes nothing
        except Exception as error:
            connection.send((False, RuntimeError(f'the result could not be sent back: {error!r}')))


class FitWorker(Executor):
    """An executor of one spawned worker process, one call at a time in submission order.

    :param cpus: the CPUs the worker may run on (None: its parent's).
    :param niceness: the worker's niceness (0 … 19; the module docstring); one below the
        parent's needs the privilege to raise priorities, without which it keeps the parent's.
    :raises ValueError: if ``cpus`` names no CPU of this machine, or ``niceness`` is out of range.
    """

    def __init__(self, cpus: Optional[Collection[int]] = None, niceness: int = NICE) -> None:
        if cpus is not None and not set(cpus) & set(range(os.cpu_count() or 1)):
            raise ValueError(f'no CPU of this machine among {sorted(cpus)}')
        if not 0 <= niceness <= NICE:
            raise ValueError(f'niceness must be in [0, {NICE}], got {niceness}')
        self._cpus = None if cpus is None else sorted(cpus)
        self._niceness = niceness
        self._context = multiprocessing.get_context('spawn')
        self._lock = threading.Lock()
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._stopped = False
        self.spawned = 0                # worker processes started: 1 + one per death
        self._start()
        threading.Thread(target=self._carry, name='fit-worker', daemon=True).start()

    def _start(self) -> None:
        self._connection, child = self._context.Pipe()
        self._process = self._context.Process(
            target=_serve, args=(child, self._cpus, self._niceness), name='fit-worker',
            daemon=True)
        self._process.start()
        child.close()
        self.spawned += 1

    def submit(self, fn, /, *args, **kwargs) -> Future:
        with self._lock:
            if self._stopped:
                raise RuntimeError('the fit worker is stopped')
            future: Future = Future()
            self._calls.put((future, fn, args, kwargs))
            return future

    def _carry(self) -> None:
        """Thread: send each call, wait for its result, set its future. Starting, reaping and
        stopping the worker all happen under ``_lock``: two threads reaping one process race,
        and the loser would take a dead worker for a live one."""
        while (call := self._calls.get()) is not None:
            future, fn, args, kwargs = call
            if not future.set_running_or_notify_cancel():
                continue
            with self._lock:
                if self._stopped:
                    future.set_exception(WorkerDied('the fit worker was stopped'))
                    continue
                if not self._process.is_alive():
                    self._connection.close()
                    self._start()
                connection, process = self._connection, self._process
            try:
                connection.send((fn, args, kwargs))
                ok, value = connection.recv()
            except (EOFError, OSError) as error:
                with self._lock:
                    process.join(1.0)
                future.set_exception(WorkerDied(
                    f'the fit worker ended (exit code {process.exitcode}) before it returned: '
                    f'{error!r}'))
                continue
            except Exception as error:   # the call or its result could not be (un)pickled
                future.set_exception(error)
                continue
            if ok:
                future.set_result(value)
            else:
                future.set_exception(value)
        self._connection.close()

    def stop(self, timeout: float = 1.0) -> bool:
        """Stop now; a call in progress fails with :class:`WorkerDied`. SIGTERM, then SIGKILL if
        the worker is still alive ``timeout`` s later; True if it had to be killed."""
        with self._lock:
            if self._stopped:
                return False
            self._stopped = True
            self._calls.put(None)
            process = self._process
            process.terminate()
            process.join(timeout)
            killed = process.is_alive()
            if killed:
                process.kill()
                process.join()
        return killed

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """:meth:`stop` (the worker is stopped whatever the arguments: a fit cannot be paused)."""
        self.stop()
