"""The dataset node alone, fed by this test with what the drive did over each step (the plant's
AppliedCommandBatch): a sample per learnt step (every stride-th), the mean over its window, in one
batch per input; a step sent twice is refused and counted, and the node goes on; a stop requested
while a batch waits to be served still publishes its samples."""

import signal
import time
from dataclasses import dataclass
from typing import List

import numpy as np
import pytest
import rclpy
import yaml
from fl_msgs.msg import (AppliedCommand, AppliedCommandBatch, DatasetStatus, LearningSample,
                         LearningSampleBatch)
from std_msgs.msg import Header

from fl_learning import qos, topics
from fl_learning.conversions import time_msg
from fl_learning.transitions import MISSING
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
    """The dataset's input as this test publishes it, and what it answers."""

    publisher: object
    samples: List[LearningSample]   # the batches' samples, in order
    batches: List[int]              # samples per batch received
    status: List[DatasetStatus]
    q: np.ndarray                   # measured q_k, k = 0 … steps
    qd: np.ndarray
    qdd_desired: np.ndarray         # of the command applied over step k
    compensation: np.ndarray

    def applied(self, *ks: int) -> None:
        """What the drive did over the steps ``ks``, in one batch."""
        steps = [AppliedCommand(
            header=Header(stamp=time_msg(k * PERIOD_NS)), name=JOINTS,
            command_stamp=time_msg(k * PERIOD_NS), fresh=True, position=self.q[k].tolist(),
            velocity=self.qd[k].tolist(), position_next=self.q[k + 1].tolist(),
            velocity_next=self.qd[k + 1].tolist(), qdd_desired=self.qdd_desired[k].tolist(),
            compensation=self.compensation[k].tolist(), effort=[0.0] * 7) for k in ks]
        self.publisher.publish(AppliedCommandBatch(header=steps[-1].header, steps=steps))

    def receive(self, batch: LearningSampleBatch) -> None:
        self.samples.extend(batch.samples)
        self.batches.append(len(batch.samples))


def start_dataset(processes, ros_node, tmp_path, steps: int, window: int, stride: int = 1):
    parameters = tmp_path / 'dataset.yaml'
    parameters.write_text(yaml.safe_dump({'dataset': {'ros__parameters': {
        'robot_description': iiwa7_urdf(), 'sample_window': window, 'status_period': 0.001,
        'learn_stride': stride}}}))
    process = processes('fl_learning', 'dataset', ['--ros-args', '--params-file', str(parameters)])
    publisher = ros_node.create_publisher(AppliedCommandBatch, topics.APPLIED_COMMAND, qos.LOOP)
    rng = np.random.default_rng(0)
    q, qd = rng.uniform(-0.5, 0.5, (2, steps + 2, 7))   # one step more for a status report
    qdd_desired, compensation = rng.uniform(-1, 1, (2, steps + 1, 7))
    feed = Feed(publisher, [], [], [], q, qd, qdd_desired, compensation)
    ros_node.create_subscription(LearningSampleBatch, topics.SAMPLES, feed.receive, qos.LOOP)
    ros_node.create_subscription(DatasetStatus, topics.DATASET_STATUS, feed.status.append,
                                 qos.STATUS)
    assert spin_until(ros_node, lambda: publisher.get_subscription_count() > 0
                      and ros_node.count_publishers(topics.SAMPLES) > 0, 30.0), process.log()
    return process, feed


def test_the_dataset_averages_its_window_and_refuses_a_step_sent_twice(processes, ros_node,
                                                                       tmp_path):
    steps = 6
    process, feed = start_dataset(processes, ros_node, tmp_path, steps, WINDOW)
    samples, q, qd, qdd_desired = feed.samples, feed.q, feed.qd, feed.qdd_desired
    for k in range(steps):
        feed.applied(k)
    assert spin_until(ros_node, lambda: len(samples) == steps, 10.0), process.log()
    feed.applied(4)
    feed.applied(steps)   # its status report carries the count
    assert spin_until(ros_node, lambda: feed.status and feed.status[-1].inputs_rejected == 1,
                      10.0), process.log()

    assert process.alive(), process.log()
    assert len(samples) == steps + 1                  # nothing published for the duplicate
    assert [stamp_of(s) for s in samples] == [(k - WINDOW + 1) * PERIOD_NS
                                              for k in range(steps + 1)]
    assert [s.usable for s in samples] == [False] * (WINDOW - 1) + [True] * (steps - WINDOW + 2)
    for k, sample in enumerate(samples[WINDOW - 1:], start=WINDOW - 1):
        window = slice(k - WINDOW + 1, k + 1)
        np.testing.assert_allclose(sample.qdd_gramian, (qd[k + 1] - qd[k - WINDOW + 1]) / (WINDOW * 1e-3),
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(sample.q, q[window].mean(axis=0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sample.qdd_desired, qdd_desired[window].mean(axis=0), rtol=1e-12)
    assert 'duplicate' in process.log()
    assert feed.batches == [1] * (steps + 1)   # one sample completed by each applied step here
    assert feed.status[-1].transitions == steps + 2   # the duplicate's included


@pytest.mark.parametrize('stride', [1, 4])
def test_a_batch_of_applied_steps_gives_one_batch_of_samples(processes, ros_node, tmp_path,
                                                             stride):
    """As the plant sends them: ten steps in one message; the samples the learner learns from
    (every stride-th: all ten, or those ending at steps 0, 4 and 8) go out in one batch, in step
    order, each eq. 12's."""
    steps = 10
    process, feed = start_dataset(processes, ros_node, tmp_path, steps, window=1, stride=stride)
    feed.applied(*range(steps))
    sampled = list(range(0, steps, stride))
    assert spin_until(ros_node, lambda: len(feed.samples) == len(sampled), 10.0), process.log()
    assert feed.batches == [len(sampled)]
    assert [stamp_of(s) for s in feed.samples] == [k * PERIOD_NS for k in sampled]
    assert all(s.usable for s in feed.samples)
    for k, sample in zip(sampled, feed.samples):
        np.testing.assert_allclose(sample.qdd_gramian, (feed.qd[k + 1] - feed.qd[k]) / 1e-3,
                                   rtol=1e-9, atol=1e-9)


def test_steps_whose_report_never_came_are_counted(processes, ros_node, tmp_path):
    """Steps 0, 1 and then 4: the reports of steps 2 and 3 were lost on the way."""
    process, feed = start_dataset(processes, ros_node, tmp_path, 5, window=1)
    for k in (0, 1, 4):
        feed.applied(k)

    def counted() -> bool:
        last = feed.status[-1] if feed.status else None
        counts = {} if last is None else dict(zip(last.drop_reasons, last.drop_counts))
        return counts.get(MISSING) == 2
    assert spin_until(ros_node, counted, 10.0), process.log()
    assert [stamp_of(s) for s in feed.samples] == [0, PERIOD_NS, 4 * PERIOD_NS]


def test_a_stop_requested_while_the_last_batch_waits_still_publishes_its_sample(
        processes, ros_node, tmp_path):
    """The node is paused, the last batch sent, SIGINT queued, the node resumed: the signal and
    the batch are pending together, and the sample still goes out (rclpy's own SIGINT handler
    shut the context down first and lost it)."""
    steps = 3
    process, feed = start_dataset(processes, ros_node, tmp_path, steps, window=1)
    for k in range(steps - 1):
        feed.applied(k)
    assert spin_until(ros_node, lambda: len(feed.samples) == steps - 1, 10.0), process.log()
    process.popen.send_signal(signal.SIGSTOP)
    try:
        feed.applied(steps - 1)
        time.sleep(0.2)
        process.popen.send_signal(signal.SIGINT)
    finally:
        process.popen.send_signal(signal.SIGCONT)
    assert spin_until(ros_node, lambda: len(feed.samples) == steps, 10.0), process.log()
    assert process.popen.wait(10.0) == 0, process.log()
    assert stamp_of(feed.samples[-1]) == (steps - 1) * PERIOD_NS and feed.samples[-1].usable


def test_two_publishers_of_one_node_name_on_an_input_are_warned_about(processes, ros_node,
                                                                      tmp_path):
    """Two nodes named plant publishing /fl_sim/applied_command (as two graphs on one domain
    would): the dataset warns once, names the topic and the node, and goes on."""
    process, _ = start_dataset(processes, ros_node, tmp_path, 1, window=1)
    twins = [rclpy.create_node('plant', context=ros_node.context) for _ in range(2)]
    try:
        for twin in twins:
            twin.create_publisher(AppliedCommandBatch, topics.APPLIED_COMMAND, qos.LOOP)
        assert spin_until(ros_node, lambda: 'plant more than once' in process.log(), 15.0), \
            process.log()
        assert process.log().count(f'{topics.APPLIED_COMMAND} has 3 publishers, plant more than '
                                   'once') == 1
        assert process.alive(), process.log()
    finally:
        for twin in twins:
            twin.destroy_node()
