"""Delivery between the nodes of one process without the middleware, as rclcpp's intra-process
communication does; rclpy has none.

In rclpy a reader in the publisher's process still costs a delivery by the middleware, an
executor event and its dispatch per message, and every publish pays for each such reader
(``./scripts/bench graph``): in the 1 kHz loop's process that is most of the messaging cost.
Here the graph's nodes create their publishers and subscriptions through this module:

* :func:`create_publisher` makes an rclpy publisher and registers it for the process. Its
  ``publish`` goes to the middleware (for readers in other processes, tools, late joiners; a
  transient-local publisher keeps its last ``depth`` for the subscriptions bound later here,
  too) and to the *taps* added to it: callables that take the message (the serialized bytes a node
  publishes, or a message object), in the publisher's thread, before ``publish`` returns. A
  recorder in the process writes through a tap (rosbag2 records high-rate topics inside their
  publishers' process).
* :func:`create_subscription` makes an rclpy subscription too, so a node works anywhere. When
  the process's nodes are all made, :func:`bind` looks at each: if its topic has publishers in
  this process, the subscription is replaced by taps on those publishers (after what a
  transient-local one kept) that queue each message for it (at most its QoS depth: a newest-only
  subscription keeps one), and the process's event loop (fl_learning.event_loop) delivers the
  queue in publication order between the middleware's events, the messages of subscriptions made
  ``control_path`` first: in realtime the state a controller answers and the command a plant
  applies do not wait behind the work the same state starts beside them (a reference tick, a
  batch of samples), which then runs in the time the loop has left before its next step. (In
  lockstep that order would hold the samples back until the loop waits for the model version
  they make, and the learner beside the loop with them.) A node never runs inside another's
  publish, so a loop of nodes (state → command → state) cannot recurse. A bound subscription has
  claimed its loop input: should a publisher in another process appear on its topic (a second
  controller, a bad actor), its messages do not reach it; the runtime reports that publisher
  (:func:`foreign_publishers`, between callbacks) in the node's log. Before, the
  subscription went back to the middleware and took both publishers' messages: a command
  re-stamped to arrive first was applied instead of the genuine one. (DDS-Security, which could
  refuse such a writer, is compiled out of the PyPI wheels' Fast DDS; with a stock ROS 2 install,
  SROS2 enclaves do it for every layout.)

A subscription's callback never takes its node down: an exception it raises (any but a
shutdown or a peer timeout, which end the node on purpose) is contained, counted in the node's
``rejections`` (fl_learning.rejections; kind ``exception``) and logged with its traceback the
first time; the node goes on with the next message.
"""

import collections
import traceback
import weakref
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile

from fl_learning.rejections import RejectionCounter

Tap = Callable[[Any], None]
"""Takes a published message: serialized bytes, or a message object."""

_PUBLISHERS: Dict[str, 'weakref.WeakSet[LocalPublisher]'] = {}
_SUBSCRIPTIONS: 'weakref.WeakKeyDictionary[Node, List[LocalSubscription]]' = \
    weakref.WeakKeyDictionary()   # alive while their node is
_READY: Deque['LocalSubscription'] = collections.deque()   # one entry per message queued
_CONTROL_PATH_READY: Deque['LocalSubscription'] = collections.deque()   # of these, served first
_FROM_MIDDLEWARE = 0   # messages the middleware delivered (from_middleware)


class LocalPublisher:
    """An rclpy publisher whose messages also go to the taps added to it (module docstring)."""

    def __init__(self, node: Node, publisher, qos: QoSProfile) -> None:
        self.publisher = publisher
        self.node_name = node.get_name()
        self._taps: List[Tap] = []
        self.local_readers = 0   # local subscriptions bound to it
        # A late joiner reads what a transient-local publisher has published (its last
        # ``depth``): kept here too, for the subscriptions bound to it later.
        self.kept: Optional[Deque[Any]] = (collections.deque(maxlen=qos.depth)
                                           if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                           else None)

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def get_subscription_count(self) -> int:
        """Readers: those the middleware matched, and the subscriptions of this process bound
        to it (recorder taps are not readers)."""
        return self.publisher.get_subscription_count() + self.local_readers

    def publish(self, message: Any) -> None:
        """Publish ``message`` (a message or its serialized bytes), then hand it to the taps."""
        self.publisher.publish(message)
        if self.kept is not None:
            self.kept.append(message)
        for tap in self._taps:
            tap(message)

    def add_tap(self, tap: Tap) -> None:
        self._taps.append(tap)

    def remove_tap(self, tap: Tap) -> None:
        self._taps.remove(tap)


def create_publisher(node: Node, message_type: type, topic: str, qos: QoSProfile) -> LocalPublisher:
    """``node.create_publisher``, registered for the taps and subscriptions of this process."""
    publisher = LocalPublisher(node, node.create_publisher(message_type, topic, qos), qos)
    _PUBLISHERS.setdefault(publisher.topic_name, weakref.WeakSet()).add(publisher)
    return publisher


def local_publishers(topic: str) -> List[LocalPublisher]:
    """The publishers of the (fully qualified) ``topic`` made in this process and still alive."""
    return list(_PUBLISHERS.get(topic, ()))


class LocalSubscription:
    """A raw subscription that takes its messages from the publishers of its process when its
    topic has any there, and from them only (module docstring)."""

    def __init__(self, node: Node, message_type: type, topic: str,
                 callback: Callable[[bytes], None], qos: QoSProfile, control_path: bool) -> None:
        callback = contained(node, node.resolve_topic_name(topic), callback)
        self.node, self.callback = node, callback
        self.ready = _CONTROL_PATH_READY if control_path else _READY
        self.subscription = node.create_subscription(message_type, topic, self._from_middleware,
                                                     qos, raw=True)
        self.topic = self.subscription.topic_name
        self.pending: Deque[Any] = collections.deque(maxlen=qos.depth)
        self.bound: List[Tuple[LocalPublisher, Tap]] = []

    def bind(self) -> bool:
        """Take the topic from its publishers in this process, if it has any, and from them
        only (the others are reported: :func:`foreign_publishers`)."""
        publishers = local_publishers(self.topic)
        if self.bound or not publishers:
            return False
        # first what a publisher kept: the middleware's reader may not have delivered it yet
        for publisher in publishers:
            for message in publisher.kept or ():
                self._queue(message)
            publisher.add_tap(self._queue)
            publisher.local_readers += 1
            self.bound.append((publisher, self._queue))
        self.node.destroy_subscription(self.subscription)
        self.subscription = None
        return True

    def _from_middleware(self, message: Any) -> None:
        count_from_middleware()
        self.callback(message)

    def _queue(self, message: Any) -> None:
        self.pending.append(message)
        self.ready.append(self)


def contained(node: Node, topic: str, callback: Callable[[Any], None]) -> Callable[[Any], None]:
    """``callback`` with its exceptions contained (module docstring)."""
    def call(message: Any) -> None:
        try:
            callback(message)
        except ExternalShutdownException:
            raise
        except Exception as error:   # a message must not end the node
            from fl_learning.node_runtime import PeerTimeout   # it imports this module
            if isinstance(error, PeerTimeout):
                raise
            errors = getattr(node, 'rejections', None)
            if not isinstance(errors, RejectionCounter):
                errors = node.rejections = RejectionCounter(node.get_logger().error)
            if not errors.counts[(topic, 'exception')]:
                node.get_logger().error(f'{topic}: a message raised, contained:\n'
                                        f'{traceback.format_exc()}')
            errors.reject(topic, 'exception', f'{type(error).__name__}: {error}')
    return call


def create_subscription(node: Node, message_type: type, topic: str,
                        callback: Callable[[bytes], None], qos: QoSProfile,
                        control_path: bool = False) -> LocalSubscription:
    """A raw subscription of ``node`` (``callback`` takes the serialized bytes) that :func:`bind`
    may serve from the publishers of this process; ``control_path``: served before the others
    (module docstring)."""
    subscription = LocalSubscription(node, message_type, topic, callback, qos, control_path)
    _SUBSCRIPTIONS.setdefault(node, []).append(subscription)
    return subscription


def bind(nodes: List[Node]) -> List[str]:
    """Serve the subscriptions of ``nodes`` whose topics are published only in this process
    from their publishers; 'node: topic' for each."""
    return [f'{s.node.get_name()}: {s.topic}' for node in nodes
            for s in _SUBSCRIPTIONS.get(node, []) if s.bind()]


def foreign_publishers(nodes: List[Node]) -> List[Tuple[Node, str, List[str]]]:
    """``(node, topic, names)`` for each subscription of ``nodes`` bound to publishers of this
    process whose topic also has publishers elsewhere (``names``: their nodes). The subscription
    stays bound: it takes its loop input from the publishers it claimed, and the others' messages
    never reach it (as one ros2_control controller claims a command interface)."""
    found = []
    for node in nodes:
        for subscription in _SUBSCRIPTIONS.get(node, []):
            topic = subscription.topic
            if subscription.bound and node.count_publishers(topic) > len(subscription.bound):
                local = [publisher.node_name for publisher, _ in subscription.bound]
                names = [info.node_name for info in node.get_publishers_info_by_topic(topic)]
                for name in local:
                    if name in names:
                        names.remove(name)
                found.append((node, topic, sorted(names)))
    return found


def deliver() -> bool:
    """Run the callback of the oldest message queued in this process for a control-path
    subscription, else of the oldest queued for another; False if none is."""
    return deliver_control_path() or _deliver_from(_READY)


def deliver_control_path() -> bool:
    """Run the callback of the oldest message queued in this process for a control-path
    subscription; False if none is."""
    return _deliver_from(_CONTROL_PATH_READY)


def _deliver_from(ready: Deque['LocalSubscription']) -> bool:
    while ready:
        subscription = ready.popleft()
        if subscription.pending:   # a newest-only subscription may have dropped older ones
            subscription.callback(subscription.pending.popleft())
            return True
    return False


def from_middleware() -> int:
    """How many messages the middleware has delivered to the process's subscriptions (those made
    here, and those whose callbacks call :func:`count_from_middleware`)."""
    return _FROM_MIDDLEWARE


def count_from_middleware() -> None:
    """Count a message the middleware delivered to a subscription made elsewhere (a recorder's),
    so that the event loop's turns for the middleware see it (fl_learning.event_loop)."""
    global _FROM_MIDDLEWARE
    _FROM_MIDDLEWARE += 1


def queued() -> bool:
    """A message is queued for a subscription of this process."""
    return bool(_CONTROL_PATH_READY or _READY)
