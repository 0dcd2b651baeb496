"""What one rclpy publish costs, by where its readers are: the largest single cost of the loop.

    python -m bench.publish measure LOCAL REMOTE   # JSON: publish times with those readers
    python -m bench.publish read SECONDS           # a reader in a process of its own

The message is the serialized 7-joint sensor_msgs/JointState the plant publishes (the loop's
nodes publish CDR bytes, fl_learning.wire), with the loop's QoS (fl_learning.qos.LOOP), spun
by rclpy's EventsExecutor as the nodes are. ``LOCAL`` readers share the publisher's process
(and its executor, spun after every publish); ``REMOTE`` readers each run in a process of
their own. The time is that of ``Publisher.publish`` alone: what a node's callback pays per
message it sends, before its readers do any work.
"""

import json
import subprocess
import sys
import time
from typing import List

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from fl_learning import qos

TOPIC = '/bench/publish'
MESSAGES = 3000
PAUSE = 3e-4        # s between publishes: about the loop's message rate, no bursts
DISCOVERY = 3.0     # s for the readers to match before measuring


def _message() -> bytes:
    message = JointState(name=[f'iiwa_joint_{i}' for i in range(1, 8)],
                         position=[0.1] * 7, velocity=[0.2] * 7, effort=[0.3] * 7)
    return serialize_message(message)


def read(seconds: float) -> None:
    """A reader in its own process, for ``seconds``."""
    node = rclpy.create_node('bench_publish_reader')
    node.create_subscription(JointState, TOPIC, lambda data: None, qos.LOOP, raw=True)
    try:
        _spin(_executor(node), seconds)
    except ExternalShutdownException:   # the measuring process terminates its readers
        pass


def _executor(node) -> EventsExecutor:
    executor = EventsExecutor()
    executor.add_node(node)
    return executor


def _spin(executor: EventsExecutor, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


def measure(local: int, remote: int) -> dict:
    """p50/p99 [µs] of ``Publisher.publish`` with ``local`` and ``remote`` matched readers."""
    readers = [subprocess.Popen([sys.executable, '-m', 'bench.publish', 'read', '30'])
               for _ in range(remote)]
    try:
        node = rclpy.create_node('bench_publish')
        publisher = node.create_publisher(JointState, TOPIC, qos.LOOP)
        for _ in range(local):
            node.create_subscription(JointState, TOPIC, lambda data: None, qos.LOOP, raw=True)
        executor = _executor(node)
        _spin(executor, DISCOVERY)
        matched = publisher.get_subscription_count()
        data, times = _message(), np.empty(MESSAGES)
        for i in range(MESSAGES):
            began = time.perf_counter()
            publisher.publish(data)
            times[i] = time.perf_counter() - began
            for _ in range(local):
                executor.spin_once(timeout_sec=0.0)
            time.sleep(PAUSE)
    finally:
        for reader in readers:
            reader.terminate()
            reader.wait(10)
    times *= 1e6
    return {'local_readers': local, 'remote_readers': remote, 'matched': matched,
            'p50_us': float(np.median(times)), 'p99_us': float(np.percentile(times, 99)),
            'messages': MESSAGES}


def main(argv: List[str]) -> int:
    rclpy.init()
    try:
        if argv[0] == 'read':
            read(float(argv[1]))
        else:
            print(json.dumps(measure(int(argv[1]), int(argv[2]))))
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
