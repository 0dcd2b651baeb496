"""Process entry point of the graph's nodes: one node alone, or several sharing one process.

Every node is reactive: its callbacks do the work as soon as what they need has arrived, so any
set of nodes can share one executor (fl_sim's ``container`` runs several in one process, where
rmw_fastrtps delivers between them in-process, without the cost of crossing processes). A node
may define ``check()``, called about every ``CHECK_PERIOD`` seconds between callbacks, to detect
a peer that stopped answering (it raises :class:`PeerTimeout`), and ``own_schedule()``, which
returns None or a callable ``(loop, between) -> exit status`` that drives the process's event
loop itself (the realtime plant's wall-clock schedule): the other nodes of the process are
served inside it, and it calls ``between()`` when it has time for the periodic checks. At most
one node of a process may have one.

Objects made before the loop starts (the nodes, their models, the imported modules) are moved
out of the garbage collector's reach (``gc.freeze``): its full collections, which walk every
tracked object, then cost what the loop itself allocates, not tens of milliseconds.

Every ``TWIN_CHECK_PERIOD`` the runtime also looks at the publishers of each topic a node takes:
two of one node name are two instances of one node (two graphs on one ROS domain, a node
started twice), whose messages both arrive. That is warned about, once per topic and count
(:class:`TwinPublishers`); the node keeps running, and its input checks stay what they are.

SIGINT/SIGTERM only request a stop (:mod:`fl_learning.stop_request`): the loop ends between two
callbacks, serves what has already arrived (up to ``DRAIN_TIMEOUT``), then destroys the nodes and
shuts the context down, in that order. A lockstep run's last state is answered and its last
sample published even when the stop comes right after the plant's last step.
"""

import gc
import os
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from fl_learning import intra_process, stop_request
from fl_learning.event_loop import EventLoop

CHECK_PERIOD = 0.1   # s, wall clock
TWIN_CHECK_PERIOD = 1.0  # s, wall clock
# rmw_dds_common's name of an endpoint's node until discovery has told which node it is.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
DRAIN_TIMEOUT = 1.0  # s: the longest a stopping process serves what has arrived
#: Environment variable: 0 keeps every subscription on the middleware (no intra-process
#: delivery; for comparisons, ``./scripts/bench graph``).
INTRA_PROCESS = 'FL_INTRA_PROCESS'
#: Environment variables: the CPUs (comma-separated) and SCHED_FIFO priority (1-99) of the
#: thread that runs the process's callbacks, applied once its nodes are made. Only that thread:
#: the middleware's threads, made before, keep the process's CPUs, so that a message from
#: another process is taken while the loop's thread computes (pinned with it, it waited up to
#: the scheduler's slice, ~3 ms, behind it). Set by fl_graph (fl_sim.graph.process_cpus).
LOOP_CPUS, LOOP_PRIORITY = 'FL_LOOP_CPUS', 'FL_LOOP_PRIORITY'


class ConfigurationError(ValueError):
    """A parameter or input that makes the node unable to start; the message says which."""


class PeerTimeout(RuntimeError):
    """A peer the lockstep loop waits for did not answer in time; the message names it."""


class Watchdog:
    """What a lockstep node is waiting for, and since when; :meth:`check` raises on timeout."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._since: Optional[float] = None
        self._what: Callable[[], str] = str

    def waiting(self, what: Callable[[], str]) -> None:
        """Start (or keep) waiting; ``what()`` describes the missing input for the error."""
        if self._since is None:
            self._since = time.monotonic()
        self._what = what

    def satisfied(self) -> None:
        self._since = None

    def check(self) -> None:
        if self._since is not None and time.monotonic() - self._since > self.timeout:
            raise PeerTimeout(f'{self._what()} within {self.timeout:g} s')


class TwinPublishers:
    """Warns when a topic ``node`` takes has two publishers of one node name (module docstring);
    endpoints whose node discovery has not named yet (:data:`UNKNOWN_NODE`) are not counted."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self._warned: Dict[str, int] = {}   # topic -> publisher count last warned about

    def check(self) -> None:
        for topic in sorted({subscription.topic_name for subscription in self.node.subscriptions}):
            names = [info.node_name for info in self.node.get_publishers_info_by_topic(topic)]
            twins = sorted({name for name in names if names.count(name) > 1 and name != UNKNOWN_NODE})
            if twins and self._warned.get(topic) != len(names):
                self.node.get_logger().warning(
                    f'{topic} has {len(names)} publishers, {", ".join(twins)} more than once: two '
                    f'instances of a node on ROS_DOMAIN_ID {self.node.context.get_domain_id()}? '
                    'Messages of both arrive here')
            self._warned[topic] = len(names) if twins else 0


def run_nodes(factories: Sequence[Callable[[], Node]], args: Optional[List[str]] = None) -> int:
    """Create the nodes, spin them until SIGINT/SIGTERM, shut down cleanly; the exit status.

    0 on a requested shutdown, 1 when a node reported a peer timeout or its own schedule
    failed, 2 when a node refused its configuration (the reason is logged).
    """
    stop_request.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: List[Node] = []
    logger = rclpy.logging.get_logger('fl')
    try:
        for make in factories:
            nodes.append(make())
        schedules = [schedule for schedule in (getattr(n, 'own_schedule', lambda: None)()
                                               for n in nodes) if schedule is not None]
        if len(schedules) > 1:
            raise ConfigurationError('two nodes with schedules of their own (realtime plants) '
                                     'cannot share a process')
        return _Runtime(nodes).run(schedules[0] if schedules else None)
    except ExternalShutdownException:
        pass
    except ConfigurationError as error:
        logger.fatal(f'configuration refused: {error}')
        return 2
    except PeerTimeout as error:
        logger.error(str(error))
        return 1
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


class _Runtime:
    """The process's event loop over its nodes, and the periodic checks between callbacks."""

    def __init__(self, nodes: Sequence[Node]) -> None:
        self.nodes = list(nodes)
        self.loop = EventLoop(nodes)
        self.logger = rclpy.logging.get_logger('fl')
        if os.environ.get(INTRA_PROCESS, '1') != '0':
            for pair in intra_process.bind(self.nodes):
                self.logger.info(f'{pair}: taken from its publisher in this process')
        self.checks = [n.check for n in nodes if hasattr(n, 'check')]
        self.twins = [TwinPublishers(n) for n in nodes]
        self.foreign: Dict[Tuple[str, str], List[str]] = {}   # (node, topic) -> warned about
        self.next_check = self.next_twin_check = time.monotonic()

    def between(self) -> None:
        """The nodes' checks every ``CHECK_PERIOD``, the twin-publisher check every
        ``TWIN_CHECK_PERIOD`` (cheap when neither is due)."""
        now = time.monotonic()
        if now >= self.next_check:
            self.next_check = now + CHECK_PERIOD
            for check in self.checks:
                check()
            for node, topic, names in intra_process.foreign_publishers(self.nodes):
                if self.foreign.get((node.get_name(), topic)) != names:
                    self.foreign[(node.get_name(), topic)] = names
                    node.get_logger().warning(
                        f'{topic}: publisher(s) {", ".join(names)} in another process ignored; '
                        f'{node.get_name()} takes {topic} from the one in its process it claimed')
        if now >= self.next_twin_check:
            self.next_twin_check = now + TWIN_CHECK_PERIOD
            for twin in self.twins:
                twin.check()

    def run(self, schedule: Optional[Callable[[EventLoop, Callable[[], None]], int]]) -> int:
        _schedule_this_thread(self.logger)
        gc.freeze()
        try:
            status = 0
            if schedule is not None:
                status = schedule(self.loop, self.between)
            while self.loop.ok():
                self.loop.spin_for(CHECK_PERIOD)
                self.between()
            self.loop.drain(DRAIN_TIMEOUT)
            return status
        finally:
            self.loop.destroy()


def _schedule_this_thread(logger) -> None:
    """Apply :data:`LOOP_CPUS` and :data:`LOOP_PRIORITY` to the calling thread (Linux: the
    calls with pid 0 concern the calling thread only); a priority the system refuses is warned
    about, and the thread keeps the default policy."""
    cpus, priority = os.environ.get(LOOP_CPUS), os.environ.get(LOOP_PRIORITY)
    if cpus:
        os.sched_setaffinity(0, {int(cpu) for cpu in cpus.split(',')})
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        except OSError as error:
            logger.warning(f'real-time priority {priority} refused ({error}): the loop runs at '
                           'the default priority')


def run_node(make_node: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """:func:`run_nodes` for one node: the ``main`` of each node executable."""
    return run_nodes([make_node], args)
