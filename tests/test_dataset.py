"""The dataset node alone, fed by this test: one sample per transition, the mean over its window,
in batches of the samples each input completes; a transition sent twice is refused and counted,
and the node goes on; a stop requested while a transition waits to be served still publishes
its sample."""

import signal
import time
from dataclasses import dataclass
from typing import Dict, List

import numpy as np
import pytest
import rclpy
import yaml
from fl_msgs.msg import (AppliedCommand, AppliedCommandBatch, DatasetStatus, LearningSample,
                         LearningSampleBatch, TorqueCommand)
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from fl_learning import qos, topics
from fl_learning.conversions import time_msg
from fl_sim.description import iiwa7_urdf
from support import spin_until
from support.malformed import JOINTS

pytestmark = pytest.mark.ros

PERIOD_NS = 1_000_000
WINDOW = 3


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@dataclass
class Feed:
    """The dataset's inputs as this test publishes them, and what it answers."""

    publishers: Dict[str, object]
    samples: List[LearningSample]   # the batches' samples, in order
    batches: List[int]              # samples per batch received
    status: List[DatasetStatus]
    q: np.ndarray
    qd: np.ndarray
    qdd_desired: np.ndarray
    compensation: np.ndarray

    def state(self, k: int) -> None:
        self.publishers[topics.JOINT_STATES].publish(JointState(
            header=Header(stamp=time_msg(k * PERIOD_NS)), name=JOINTS, position=self.q[k].tolist(),
            velocity=self.qd[k].tolist(), effort=[0.0] * 7))

    def command(self, k: int) -> None:
        self.publishers[topics.TORQUE_COMMAND].publish(TorqueCommand(
            header=Header(stamp=time_msg(k * PERIOD_NS)), name=JOINTS, effort=[0.0] * 7,
            effort_nominal=[0.0] * 7, compensation=self.compensation[k].tolist(),
            qdd_desired=self.qdd_desired[k].tolist()))

    def command_and_report(self, k: int) -> None:
        self.command(k)
        self.applied(k)

    def applied(self, *ks: int) -> None:
        """What the plant applied over the steps ``ks``, in one batch."""
        steps = [AppliedCommand(header=Header(stamp=time_msg(k * PERIOD_NS)),
                                command_stamp=time_msg(k * PERIOD_NS)) for k in ks]
        self.publishers[topics.APPLIED_COMMAND].publish(AppliedCommandBatch(header=steps[-1].header,
                                                                            steps=steps))

    def receive(self, batch: LearningSampleBatch) -> None:
        self.samples.extend(batch.samples)
        self.batches.append(len(batch.samples))


def start_dataset(processes, ros_node, tmp_path, steps: int, window: int, stride: int = 1):
    parameters = tmp_path / 'dataset.yaml'
    parameters.write_text(yaml.safe_dump({'dataset': {'ros__parameters': {
        'robot_description': iiwa7_urdf(), 'sample_window': window, 'status_period': 0.001,
        'stride': stride}}}))
    process = processes('fl_learning', 'dataset', ['--ros-args', '--params-file', str(parameters)])
    publishers = {topic: ros_node.create_publisher(kind, topic, qos.LOOP) for topic, kind in (
        (topics.JOINT_STATES, JointState), (topics.TORQUE_COMMAND, TorqueCommand),
        (topics.APPLIED_COMMAND, AppliedCommandBatch))}
    rng = np.random.default_rng(0)
    q, qd = rng.uniform(-0.5, 0.5, (2, steps + 2, 7))
    qdd_desired, compensation = rng.uniform(-1, 1, (2, steps, 7))
    feed = Feed(publishers, [], [], [], q, qd, qdd_desired, compensation)
    ros_node.create_subscription(LearningSampleBatch, topics.SAMPLES, feed.receive, qos.LOOP)
    ros_node.create_subscription(DatasetStatus, topics.DATASET_STATUS, feed.status.append,
                                 qos.STATUS)
    assert spin_until(ros_node, lambda: all(p.get_subscription_count() for p in publishers.values())
                      and ros_node.count_publishers(topics.SAMPLES) > 0, 30.0), process.log()
    return process, feed


def test_the_dataset_averages_its_window_and_refuses_a_transition_sent_twice(processes, ros_node,
                                                                             tmp_path):
    steps = 6
    process, feed = start_dataset(processes, ros_node, tmp_path, steps, WINDOW)
    samples, status, q, qd, qdd_desired = feed.samples, feed.status, feed.q, feed.qd, feed.qdd_desired
    for k in range(steps):
        feed.state(k)
        feed.command_and_report(k)
    feed.state(steps)
    assert spin_until(ros_node, lambda: len(samples) == steps, 10.0), process.log()
    feed.state(2)
    feed.state(3)
    feed.applied(2)
    feed.state(steps + 1)   # its status report carries the count
    assert spin_until(ros_node, lambda: status and status[-1].inputs_rejected == 1, 10.0), \
        process.log()

    assert process.alive(), process.log()
    assert len(samples) == steps                      # nothing published for the duplicate
    assert [stamp_of(s) for s in samples] == [(k - WINDOW + 1) * PERIOD_NS for k in range(steps)]
    assert [s.usable for s in samples] == [False] * (WINDOW - 1) + [True] * (steps - WINDOW + 1)
    for k, sample in enumerate(samples[WINDOW - 1:], start=WINDOW - 1):
        window = slice(k - WINDOW + 1, k + 1)
        np.testing.assert_allclose(sample.qdd_gramian, (qd[k + 1] - qd[k - WINDOW + 1]) / (WINDOW * 1e-3),
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(sample.q, q[window].mean(axis=0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sample.qdd_desired, qdd_desired[window].mean(axis=0), rtol=1e-12)
    assert 'duplicate' in process.log()
    assert feed.batches == [1] * steps   # one sample completed by each applied step here


@pytest.mark.parametrize('stride', [1, 4])
def test_a_batch_of_applied_steps_gives_one_batch_of_samples(processes, ros_node, tmp_path, stride):
    """As the plant sends them: ten steps' states and commands, then what was applied over the
    ten in one message; the samples the learner learns from (every stride-th: all ten, or those
    ending at steps 0, 4 and 8) go out in one batch, in step order, each eq. 12's."""
    steps = 10
    process, feed = start_dataset(processes, ros_node, tmp_path, steps, window=1, stride=stride)
    for k in range(steps):
        feed.state(k)
        feed.command(k)
    feed.state(steps)

    def all_in() -> bool:   # each state brings a status: what has arrived (a later state is new)
        feed.state(steps + 1)
        return bool(feed.status) and feed.status[-1].commands_received == steps
    assert spin_until(ros_node, all_in, 10.0), process.log()
    feed.applied(*range(steps))
    sampled = list(range(0, steps, stride))
    assert spin_until(ros_node, lambda: len(feed.samples) == len(sampled), 10.0), process.log()
    assert feed.batches == [len(sampled)]
    assert [stamp_of(s) for s in feed.samples] == [k * PERIOD_NS for k in sampled]
    assert all(s.usable for s in feed.samples)
    for k, sample in zip(sampled, feed.samples):
        np.testing.assert_allclose(sample.qdd_gramian, (feed.qd[k + 1] - feed.qd[k]) / 1e-3,
                                   rtol=1e-9, atol=1e-9)


def test_a_stop_requested_while_the_last_state_waits_still_publishes_its_sample(processes, ros_node,
                                                                                tmp_path):
    """The node is paused, the state that completes the last transition sent, SIGINT queued, the
    node resumed: the signal and the state are pending together, and the sample still goes out
    (rclpy's own SIGINT handler shut the context down first and lost it)."""
    steps = 3
    process, feed = start_dataset(processes, ros_node, tmp_path, steps, window=1)
    for k in range(steps):
        feed.state(k)
        feed.command_and_report(k)
    assert spin_until(ros_node, lambda: len(feed.samples) == steps - 1, 10.0), process.log()
    process.popen.send_signal(signal.SIGSTOP)
    try:
        feed.state(steps)
        time.sleep(0.2)
        process.popen.send_signal(signal.SIGINT)
    finally:
        process.popen.send_signal(signal.SIGCONT)
    assert spin_until(ros_node, lambda: len(feed.samples) == steps, 10.0), process.log()
    assert process.popen.wait(10.0) == 0, process.log()
    assert stamp_of(feed.samples[-1]) == (steps - 1) * PERIOD_NS and feed.samples[-1].usable


def test_two_publishers_of_one_node_name_on_an_input_are_warned_about(processes, ros_node,
                                                                      tmp_path):
    """Two nodes named plant publishing /joint_states (as two graphs on one domain would): the
    dataset warns once, names the topic and the node, and goes on."""
    process, _ = start_dataset(processes, ros_node, tmp_path, 1, window=1)
    twins = [rclpy.create_node('plant', context=ros_node.context) for _ in range(2)]
    try:
        for twin in twins:
            twin.create_publisher(JointState, topics.JOINT_STATES, qos.LOOP)
        assert spin_until(ros_node, lambda: 'plant more than once' in process.log(), 15.0), \
            process.log()
        assert process.log().count('/joint_states has 3 publishers, plant more than once') == 1
        assert process.alive(), process.log()
    finally:
        for twin in twins:
            twin.destroy_node()
