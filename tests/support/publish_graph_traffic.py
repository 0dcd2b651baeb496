"""Publish COUNT messages on each graph topic at RATE Hz (wall clock), /robot_description once.

Usage: python publish_graph_traffic.py COUNT [--rate HZ] [--topics T ...] [--await T ...]
       [--subscribers N]

Starts once each topic of --await (default: all published) has N subscribers (prints
"publishing"), prints "published COUNT", waits until the subscribers acknowledged every message
(prints "acknowledged"), exits 0.
"""

import argparse
import sys
import time
from pathlib import Path

import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile

sys.path.insert(0, str(Path(__file__).parents[1]))
from support.graph_traffic import (LATCHED_TOPICS, RATE_TOPICS, TrafficMessages,  # noqa: E402
                                   message_type)


def wait_for_subscribers(publishers, count: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while any(publisher.get_subscription_count() < count for publisher in publishers):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('count', type=int)
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--subscribers', type=int, default=1)
    parser.add_argument('--topics', nargs='+', default=sorted({**RATE_TOPICS, **LATCHED_TOPICS}))
    parser.add_argument('--await', nargs='+', dest='awaited', metavar='TOPIC')
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('graph_traffic')
    messages = TrafficMessages({**RATE_TOPICS, **LATCHED_TOPICS})
    # A 1 s history (the loop's is 0.1 s): a reliable KEEP_LAST writer overwrites what a reader
    # has not acknowledged, so a subscriber descheduled for longer than the history on a loaded
    # 2-core machine loses messages (seen: 30 and 150 in a row, counted as drops by the recorder).
    # What is under test is the recorder keeping up and writing every message, not that depth.
    publishers = {topic: node.create_publisher(message_type(type_name), topic, 1000)
                  for topic, type_name in RATE_TOPICS.items() if topic in args.topics}
    latched = {topic: node.create_publisher(
        message_type(type_name), topic,
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        for topic, type_name in LATCHED_TOPICS.items() if topic in args.topics}
    for topic, publisher in latched.items():
        publisher.publish(messages.templates[topic])
    everyone = {**publishers, **latched}
    awaited = [everyone[topic] for topic in (args.awaited or everyone)]
    if not wait_for_subscribers(awaited, args.subscribers, timeout=30.0):
        print('subscribers never matched', flush=True)
        return 3
    print('publishing', flush=True)
    start = time.perf_counter()
    for k in range(args.count):
        delay = start + k / args.rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        for topic, publisher in publishers.items():
            publisher.publish(messages.at(topic, k, args.rate))
    print(f'published {args.count} in {time.perf_counter() - start:.3f} s', flush=True)
    acknowledged = all(publisher.wait_for_all_acked(Duration(seconds=30))
                       for publisher in everyone.values())
    print('acknowledged' if acknowledged else 'not acknowledged', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if acknowledged else 4


if __name__ == '__main__':
    sys.exit(main())
