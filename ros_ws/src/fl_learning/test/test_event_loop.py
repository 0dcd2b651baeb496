"""EventLoop: a wait whose timeout has already passed still serves a ready callback."""

import time

import rclpy
from rclpy.node import Node
from std_msgs.msg import String

from fl_learning import qos
from fl_learning.event_loop import EventLoop


def test_a_late_wait_still_takes_a_message_that_has_arrived():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Node('event_loop_probe', context=context)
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
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
