"""How the graph's nodes spin: rclpy's EventsExecutor, one callback at a time, with timeouts.

Why: at 1 kHz every node receives several messages per step, and rclpy's SingleThreadedExecutor
rebuilds an rcl wait set over every entity of the node and drives a Python generator per callback.
Measured here (``./scripts/bench graph``), receiving one JointState costs several times more CPU
through it than through the EventsExecutor (rclpy.experimental), which waits in C++ on the
middleware's events. That difference decides whether the lockstep loop can keep up in real time.

Two observations about the EventsExecutor of rclpy 7.1.6 shape this class: ``spin()`` does not
return on SIGINT, so the loop spins in ``spin_once(timeout)`` slices and checks the context in
between; and ``spin_once`` runs at most one callback, so conditions are re-checked after every
message. Services, parameters and the ``/clock`` time source run in the same thread as the
subscriptions, between two messages. Messages the process's own nodes publish to each other
without the middleware (fl_learning.intra_process) are delivered first, one per call, in the
order they were published, with one exception: after a control-path message (realtime: the
state a controller answers, the command a plant applies) the middleware has a turn, its ready
events while they are the nodes' messages (up to ``MIDDLEWARE_TURN``), before the rest of the
process's own traffic. Otherwise what arrives from
other processes for the loop (the MPC's acceleration commands, the learner's model versions)
waits until that traffic is served, which in a busy 1 kHz loop is steps later (measured: half the
realtime commands computed from an ended plan, the arm unstable).

A stop request (SIGINT/SIGTERM counted by :mod:`fl_learning.stop_request`) ends the loops between
two callbacks; :func:`drain` then serves what has already arrived, so that the answer to a last
message still goes out.
"""

import time
from typing import Callable, Optional, Sequence, Union

from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from fl_learning import intra_process, stop_request

SLICE = 0.1  # s: the longest the loop blocks before checking for shutdown
QUIET = 0.1  # s: draining ends once nothing arrived for this long
#: Most middleware events served in a turn: in a slow realtime run one a step was too few (the
#: recorder's copies of the same messages come too), plans waited behind model versions for
#: 3 ms and more, and after the whole machine stalled for 40 ms the backlog kept the controller on
#: an old plan for 40 ms more. An empty look costs ~25 µs.
MIDDLEWARE_TURN = 16
MIDDLEWARE_TURN_TIME = 3e-4   # s: the longest a turn goes on (the next step must not wait)


class EventLoop:
    """Spin nodes; block only until a condition holds, a timeout passes, or shutdown."""

    def __init__(self, nodes: Union[Node, Sequence[Node]]) -> None:
        self._nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
        self._context = self._nodes[0].context
        self._executor = EventsExecutor(context=self._context)
        self._middleware_turn = False   # a control-path message was served since its last turn
        for node in self._nodes:
            self._executor.add_node(node)

    def ok(self) -> bool:
        """No stop was requested and the context is valid."""
        return not stop_request.requested() and self._context.ok()

    def spin_once(self, timeout: float) -> None:
        """Run at most one ready callback, waiting up to ``timeout`` seconds for one."""
        if self.ok():
            self._serve_one(timeout)

    def _serve_one(self, timeout: float) -> None:
        """A control-path message of the process's own nodes; else, once after those, the ready
        events of the middleware (up to ``MIDDLEWARE_TURN`` or ``MIDDLEWARE_TURN_TIME``, as long
        as each delivers a message); else another message of the process's nodes; else one of
        the middleware's events, waited for up to ``timeout``."""
        if intra_process.deliver_control_path():
            self._middleware_turn = True
        elif self._middleware_turn:
            self._middleware_turn = False
            ends = time.monotonic() + MIDDLEWARE_TURN_TIME
            for _ in range(MIDDLEWARE_TURN):   # while they are the nodes' messages
                delivered = intra_process.from_middleware()
                self._executor.spin_once(timeout_sec=0.0)
                if intra_process.from_middleware() == delivered or time.monotonic() > ends:
                    break
        elif not intra_process.deliver():
            self._executor.spin_once(timeout_sec=max(0.0, min(timeout, SLICE)))

    def spin_until(self, done: Callable[[], bool], timeout: Optional[float]) -> bool:
        """Spin until ``done()``; False if ``timeout`` seconds pass first or on shutdown. A
        timeout that has already passed still serves one message of the process's nodes and one
        ready event of the middleware: a loop that runs late (the realtime plant behind its
        schedule) keeps taking both."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not done():
            if not self.ok():
                return False
            remaining = SLICE if deadline is None else deadline - time.monotonic()
            if remaining <= 0.0:
                intra_process.deliver()
                self._executor.spin_once(timeout_sec=0.0)
                return done()
            self._serve_one(remaining)
        return True

    def spin_for(self, seconds: float) -> None:
        """Serve callbacks for ``seconds`` (or until shutdown)."""
        self.spin_until(lambda: False, seconds)

    def drain(self, timeout: float) -> None:
        """After a stop request: :func:`drain` with one callback per slice."""
        if self._context.ok():
            drain(lambda seconds: intra_process.deliver()
                  or self._executor.spin_once(timeout_sec=seconds), timeout)

    def destroy(self) -> None:
        for node in self._nodes:
            self._executor.remove_node(node)
        self._executor.shutdown()


def drain(spin: Callable[[float], None], timeout: float,
          served: Optional[Callable[[], int]] = None) -> None:
    """Serve what has arrived until ``QUIET`` s pass with nothing served, ``timeout`` s pass, or
    a second signal comes.

    ``spin(seconds)`` serves callbacks for at most that long; ``served()``, if the caller
    counts, is the number of messages served so far. Without it, a slice that returned early
    served a callback and one that waited all of ``QUIET`` was quiet.
    """
    deadline = time.monotonic() + timeout
    while stop_request.signals() < 2 and time.monotonic() < deadline:
        before, started = served() if served else 0, time.monotonic()
        spin(QUIET)
        quiet = served() == before if served else time.monotonic() - started >= QUIET
        if quiet:
            return
