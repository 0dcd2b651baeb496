"""SIGINT/SIGTERM as a request to stop: a count the process's loops read, never an exception.

rclpy's own handlers (``SignalHandlerOptions.ALL``) shut the context down from a signal thread
and raise KeyboardInterrupt in the main thread wherever it happens to be. Inside a callback that
loses work: a publish on the shut-down context fails (the answer to the last state never leaves),
and a recorder interrupted in the middle of a write can leave a chunk that does not parse. With
:func:`install` (and ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``) a signal only
counts. The first asks the process to stop after the callback it is in, once it has served what
already arrived (:meth:`fl_learning.event_loop.EventLoop.drain`); a second, to stop at once.
The count belongs to the process, as signals do.

A process that does not stop is killed by its supervisor; before that, SIGUSR1 makes it write
every thread's stack to stderr (:data:`STACK_DUMP_SIGNAL`, Python's faulthandler), so its log
says where it was stuck.
"""

import contextlib
import faulthandler
import signal
from typing import Callable, Iterator

#: The signal on which an installed process writes every thread's stack to stderr.
STACK_DUMP_SIGNAL = signal.SIGUSR1

_signals = 0


def install() -> None:
    """Count SIGINT and SIGTERM from now on, and dump the stacks on SIGUSR1 (call from the
    main thread)."""
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, _count)
    faulthandler.register(STACK_DUMP_SIGNAL, all_threads=True)


@contextlib.contextmanager
def counting() -> Iterator[Callable[[], bool]]:
    """Within the block SIGINT and SIGTERM only count, as after :func:`install`; yields
    ``stopped()``: whether one came in the block. The handlers from before come back after it
    (Python's defaults where they had been set outside Python, e.g. by rclpy)."""
    start = _signals
    previous = {number: signal.signal(number, _count) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield lambda: _signals > start
    finally:
        defaults = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
        for number, handler in previous.items():
            signal.signal(number, defaults[number] if handler is None else handler)


def _count(number, frame) -> None:
    global _signals
    _signals += 1


def signals() -> int:
    """SIGINT/SIGTERM received since :func:`install`."""
    return _signals


def requested() -> bool:
    """True once a stop was requested."""
    return _signals > 0
