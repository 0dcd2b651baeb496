"""Bare rclpy ping-pong between two processes: the ceiling of a lockstep step over DDS.

    python -m fl_sim.pingpong echo            # answers every /bench/ping with a /bench/pong
    python -m fl_sim.pingpong ping SECONDS    # prints round trips per second (JSON) and exits

:func:`measure` runs both. The message is a 7-joint sensor_msgs/JointState, as the plant sends;
QoS as the loop's (fl_learning.qos.LOOP); the default SingleThreadedExecutor — what a plain rclpy
node gets. ``scripts/bench graph`` and the experiment (before each scenario) measure it, so a
real-time factor can be read against the ceiling of the same machine at the same time.
"""

import json
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from sensor_msgs.msg import JointState

from fl_learning import qos

JOINTS = [f'iiwa_joint_{i}' for i in range(1, 8)]


def echo() -> None:
    node = rclpy.create_node('bench_echo')
    publisher = node.create_publisher(JointState, '/bench/pong', qos.LOOP)
    node.create_subscription(JointState, '/bench/ping', publisher.publish, qos.LOOP)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


#: [s] the longest the ping waits for the echo to be discovered, and for any one answer.
DISCOVERY_TIMEOUT, ANSWER_TIMEOUT = 30.0, 5.0


def ping(seconds: float) -> dict:
    """Round trips in ``seconds``; RuntimeError if the echo is not discovered, or an answer
    does not come, in time (the message says which)."""
    node = rclpy.create_node('bench_ping')
    publisher = node.create_publisher(JointState, '/bench/ping', qos.LOOP)
    state = {'received': 0}
    node.create_subscription(JointState, '/bench/pong',
                             lambda msg: state.__setitem__('received', state['received'] + 1), qos.LOOP)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while publisher.get_subscription_count() == 0 or node.count_publishers('/bench/pong') == 0:
        if time.monotonic() > deadline:
            raise RuntimeError(f'ping-pong: the echo was not discovered within '
                               f'{DISCOVERY_TIMEOUT:g} s')
        executor.spin_once(timeout_sec=0.1)
    msg = JointState(name=JOINTS, position=[0.0] * 7, velocity=[0.0] * 7, effort=[0.0] * 7)
    sent, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds:
        publisher.publish(msg)
        sent += 1
        deadline = time.monotonic() + ANSWER_TIMEOUT
        while state['received'] < sent:
            if time.monotonic() > deadline:
                raise RuntimeError(f'ping-pong: no answer to ping {sent} within '
                                   f'{ANSWER_TIMEOUT:g} s ({state["received"]} answered)')
            executor.spin_once(timeout_sec=0.1)
    elapsed = time.perf_counter() - started
    return {'round_trips': sent, 'seconds': elapsed, 'round_trips_per_s': sent / elapsed}


def measure(seconds: float) -> dict:
    """Round trips in ``seconds`` between an echo and a ping process (``round_trips``,
    ``seconds``, ``round_trips_per_s``); RuntimeError if they do not complete."""
    echoing = subprocess.Popen([sys.executable, '-m', 'fl_sim.pingpong', 'echo'])
    try:
        out = subprocess.run([sys.executable, '-m', 'fl_sim.pingpong', 'ping', str(seconds)],
                             capture_output=True, text=True, timeout=seconds + 60.0)
    except subprocess.TimeoutExpired as error:
        raise RuntimeError(f'ping-pong: no answer within {error.timeout:.0f} s') from error
    finally:
        _stop(echoing)
    if out.returncode != 0:
        raise RuntimeError(f'ping-pong failed ({out.returncode}): {out.stderr.strip()[-500:]}')
    return json.loads(out.stdout)


def _stop(process: subprocess.Popen, timeout: float = 5.0) -> None:
    """SIGINT (what rclpy turns into a clean shutdown), SIGKILL if it is still alive ``timeout``
    s later: an rclpy process can hang in its shutdown, and the echo has nothing left to write."""
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def main() -> None:
    rclpy.init()
    try:
        if sys.argv[1] == 'echo':
            echo()
        else:
            print(json.dumps(ping(float(sys.argv[2]))), flush=True)
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
