"""EventLoop: a late wait still serves what is ready; local deliveries, control path first, a
transient-local publisher's history to a subscription bound after it was published."""

import time

import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import String

from fl_learning import intra_process, qos
from fl_learning.event_loop import EventLoop


@pytest.fixture
def node():
    """A node in a context of its own, shut down after the test."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        probe = Node('event_loop_probe', context=context)
        yield probe
        probe.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_late_wait_still_takes_a_message_that_has_arrived(node):
    received = []
    node.create_subscription(String, 'probe', received.append, qos.LOOP)
    publisher = node.create_publisher(String, 'probe', qos.LOOP)
    loop = EventLoop(node)
    publisher.publish(String(data='x'))
    time.sleep(0.5)   # delivered to the subscription by now, not yet taken
    assert received == []
    # Each late wait serves one ready callback; other events (the node's own) may come first.
    assert any(loop.spin_until(lambda: bool(received), timeout=0.0) for _ in range(10))
    assert [m.data for m in received] == ['x']
    assert not loop.spin_until(lambda: len(received) > 1, timeout=0.0)   # nothing else came
    loop.destroy()


def test_a_late_wait_takes_a_local_message_and_a_middleware_one(node):
    """Behind schedule, one wait serves one message of the process's own nodes and one from the
    middleware: a loop that keeps overrunning still takes what other processes send."""
    received = []
    node.create_subscription(String, 'remote', received.append, qos.LOOP)
    remote = node.create_publisher(String, 'remote', qos.LOOP)
    local = intra_process.create_publisher(node, String, 'local', qos.LOOP)
    intra_process.create_subscription(node, String, 'local', received.append, qos.LOOP)
    assert intra_process.bind([node]) == ['event_loop_probe: /local']
    loop = EventLoop(node)
    remote.publish(String(data='from the middleware'))
    time.sleep(0.5)
    local.publish(String(data='local'))
    assert any(loop.spin_until(lambda: len(received) == 2, timeout=0.0) for _ in range(10))
    assert received[0].data == 'local' and received[1].data == 'from the middleware'
    loop.destroy()


def test_control_path_messages_are_delivered_first(node):
    """Queued in the order side, control, side, control: the control-path subscription's two
    come first, each subscription's in publication order."""
    order = []
    side = intra_process.create_publisher(node, String, 'side', qos.LOOP)
    control = intra_process.create_publisher(node, String, 'control', qos.LOOP)
    intra_process.create_subscription(node, String, 'side', order.append, qos.LOOP)
    intra_process.create_subscription(node, String, 'control', order.append, qos.LOOP,
                                      control_path=True)
    assert len(intra_process.bind([node])) == 2
    for publisher, data in ((side, 's1'), (control, 'c1'), (side, 's2'), (control, 'c2')):
        publisher.publish(String(data=data))
    while intra_process.deliver():
        pass
    assert [m.data for m in order] == ['c1', 'c2', 's1', 's2']


def test_a_subscription_bound_late_gets_what_a_transient_local_publisher_kept(node):
    """Published before the subscription is bound (the learner's version 0 before the nodes of
    its process are all made): the bound subscription still receives the publisher's last
    ``depth``, as a late joiner of a transient-local writer does through the middleware."""
    received = []
    kept = intra_process.create_publisher(node, String, 'kept', qos.LATCHED)
    volatile = intra_process.create_publisher(node, String, 'volatile', qos.STATUS)
    for data in ('first', 'second'):   # depth 1: the newest is kept
        kept.publish(String(data=data))
        volatile.publish(String(data=data))
    intra_process.create_subscription(node, String, 'kept', received.append, qos.LATCHED)
    intra_process.create_subscription(node, String, 'volatile', received.append, qos.STATUS)
    assert len(intra_process.bind([node])) == 2
    while intra_process.deliver():
        pass
    assert [m.data for m in received] == ['second']


def test_a_callback_that_raises_is_contained_counted_and_the_next_message_served(node):
    received = []

    def fragile(message) -> None:
        if message.data == 'bad':
            raise ZeroDivisionError('division by zero in the callback')
        received.append(message.data)

    local = intra_process.create_publisher(node, String, 'fragile', qos.LOOP)
    intra_process.create_subscription(node, String, 'fragile', fragile, qos.LOOP)
    assert intra_process.bind([node]) == ['event_loop_probe: /fragile']
    for data in ('good', 'bad', 'bad', 'after'):
        local.publish(String(data=data))
    while intra_process.deliver():
        pass
    assert received == ['good', 'after']
    assert node.rejections.counts[('/fragile', 'exception')] == 2
    assert node.rejections.last_reason == \
        '/fragile: ZeroDivisionError: division by zero in the callback'
