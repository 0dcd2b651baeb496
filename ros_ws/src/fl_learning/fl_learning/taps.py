"""Publishers that a recorder in the same process reads directly, without a middleware delivery.

rosbag2 records high-rate topics inside their publishers' process (a composable recorder with
intra-process communication), so that recording does not add a reader, with its delivery and
its callback, to every message. rclpy has no intra-process path: a reader in the process costs
a delivery by the middleware and an executor callback per message (``./scripts/bench graph``).
Here the graph's nodes create their publishers with :func:`create_publisher`, which registers
them for the process; a recorder in the process finds a topic's publishers with
:func:`local_publishers` and adds a *tap* to each: every publish then also hands the message
(the serialized bytes a node publishes, or a message object) to the tap, in the publisher's
thread, before ``publish`` returns. Readers in other processes get the message from the
middleware as before.
"""

import weakref
from typing import Any, Callable, Dict, List

from rclpy.node import Node
from rclpy.qos import QoSProfile

Tap = Callable[[Any], None]
"""Takes a published message: serialized bytes, or a message object."""

_PUBLISHERS: Dict[str, 'weakref.WeakSet[TappedPublisher]'] = {}


class TappedPublisher:
    """An rclpy publisher whose messages also go to the taps added to it (module docstring)."""

    def __init__(self, node: Node, publisher) -> None:
        self.publisher = publisher
        self.node_name = node.get_name()
        self.node_namespace = node.get_namespace()
        self._taps: List[Tap] = []

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def get_subscription_count(self) -> int:
        """Readers the middleware has matched (taps are not readers)."""
        return self.publisher.get_subscription_count()

    def publish(self, message: Any) -> None:
        """Publish ``message`` (a message or its serialized bytes), then hand it to the taps."""
        self.publisher.publish(message)
        for tap in self._taps:
            tap(message)

    def add_tap(self, tap: Tap) -> None:
        self._taps.append(tap)

    def remove_tap(self, tap: Tap) -> None:
        self._taps.remove(tap)


def create_publisher(node: Node, message_type: type, topic: str,
                     qos: QoSProfile) -> TappedPublisher:
    """``node.create_publisher``, registered for a recorder in this process."""
    publisher = TappedPublisher(node, node.create_publisher(message_type, topic, qos))
    _PUBLISHERS.setdefault(publisher.topic_name, weakref.WeakSet()).add(publisher)
    return publisher


def local_publishers(topic: str) -> List[TappedPublisher]:
    """The publishers of the (fully qualified) ``topic`` made in this process and still alive."""
    return list(_PUBLISHERS.get(topic, ()))
