"""dataset: learning samples (eq. 12) from consecutive states, without any torque measurement.

Pairs x_k, x_{k+1} (``/joint_states``) with the TorqueCommand the drive applied over the step
(``/fl_sim/applied_command`` names it by stamp, in batches of steps; ``/fl/torque_command``
carries its q̈_d and f), reconstructs q̈_g,k with the controllability Gramian
(fl_learning.gramian), forms Y_k = M̂(q_k)(q̈_d,k − q̈_g,k) + f_k and publishes on ``/fl/samples``
the sample ending at step k: the mean over the last ``sample_window`` N transitions
(fl_learning.sample_window; N = 1: the paper's X = (q_k, q̇_k, q̈_g,k)), stamped with its window
[t_{k−N+1}, t_{k+1}]. The samples an input completes go out together, in one LearningSampleBatch
(a batch of applied steps completes a batch of samples): the learner beside the loop wakes per
batch, not per step.

The learner learns from every ``stride``-th sample (fl_learning.learning), so only those are made:
the samples ending at a step e ≡ 0 (mod ``stride``), from the transitions of their windows; the
others' transitions are paired and counted but not computed (3 of 4 at the default stride: the
dataset's work in the loop's process, cut by as much). Each of those samples is published, usable
or not (a saturated step, a hold command), so that the learner in lockstep can wait for sample k
without guessing; ``stride`` must divide the learner's (fl_graph gives both the same). Drops are
counted by reason and reported on ``/fl/dataset_status``.
"""

import sys
import time

from fl_msgs.msg import AppliedCommandBatch, DatasetStatus, LearningSampleBatch, TorqueCommand
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from fl_learning import qos, topics
from fl_learning.conversions import time_msg
from fl_learning.node_runtime import run_node
from fl_learning.parameters import declare
from fl_learning.rejections import RejectionCounter
from fl_learning.robot_description import nominal_model
from fl_learning.robot_model import RobotModel
from fl_learning.sample_window import (Sample, SampleWindow, in_sampled_window,
                                       transition_values)
from fl_learning.settings import LearningSettings
from fl_learning.intra_process import create_publisher, create_subscription
from fl_learning.transitions import Command, Transition, TransitionPairer
from fl_learning.validation import InvalidInput
from fl_learning.input_bounds import InputBounds
from fl_learning.wire import Wire


class DatasetNode(Node):

    def __init__(self) -> None:
        super().__init__('dataset')
        rate = declare(self, 'rate', 1000.0, 'plant steps per second of sim time [Hz]',
                       (10.0, 10000.0))
        horizon = declare(self, 'pairing_horizon', 0.5, 'sim seconds a part waits for the rest '
                          'of its transition before it is dropped', (0.001, 60.0))
        window = declare(self, 'sample_window', LearningSettings().sample_window, 'transitions '
                         'averaged into one sample (1: two consecutive states, the paper)', (1, 100))
        self.stride = declare(self, 'stride', LearningSettings().stride, 'make the samples ending '
                              'at every stride-th step only (a divisor of the learner\'s stride)',
                              (1, 1000))
        self.status_period_ns = round(1e9 * declare(self, 'status_period', 0.1,
                                                    'DatasetStatus period [sim s]', (0.001, 10.0)))
        self.model: RobotModel = nominal_model(self)
        self.names = list(self.model.joint_names)
        self.wire = Wire(self.names, bounds=InputBounds.from_limits(self.model.limits))
        self.period_ns = round(1e9 / rate)
        self.period = self.period_ns * 1e-9
        self.pairer = TransitionPairer(self.period_ns, round(horizon * 1e9))
        self.window = SampleWindow(window, round(horizon * rate) + window)
        self.rejections = RejectionCounter(self.get_logger().warning)
        self.status = DatasetStatus()

        self.sample_pub = create_publisher(self, LearningSampleBatch, topics.SAMPLES, qos.LOOP)
        self.status_pub = create_publisher(self, DatasetStatus, topics.DATASET_STATUS, qos.STATUS)
        create_subscription(self, JointState, topics.JOINT_STATES, self._on_state, qos.LOOP)
        create_subscription(self, TorqueCommand, topics.TORQUE_COMMAND, self._on_command, qos.LOOP)
        create_subscription(self, AppliedCommandBatch, topics.APPLIED_COMMAND, self._on_applied,
                            qos.LOOP)
        self.get_logger().info(f'dataset ready: {self.model.n} joints, T = {self.period * 1e3:g} ms, '
                               f'{window} transition(s) per sample, one every {self.stride} steps')

    def _on_state(self, data: bytes) -> None:
        try:
            state = self.wire.read_state(data)
        except InvalidInput as error:
            return self._reject(topics.JOINT_STATES, error)
        self.status.states_received += 1
        self._publish(self.pairer.add_state(state))
        if state.stamp % self.status_period_ns == 0:
            self._publish_status(state.stamp)

    def _on_command(self, data: bytes) -> None:
        try:
            reading = self.wire.read_torque(data)
        except InvalidInput as error:
            return self._reject(topics.TORQUE_COMMAND, error)
        self.status.commands_received += 1
        self._publish(self.pairer.add_command(Command(reading.stamp, reading.qdd_desired,
                                                      reading.compensation, reading.effort)))

    def _on_applied(self, data: bytes) -> None:
        try:
            steps = self.wire.read_applied(data)
        except InvalidInput as error:
            return self._reject(topics.APPLIED_COMMAND, error)
        self.status.applied_received += len(steps)
        self._publish([transition for applied in steps
                       for transition in self.pairer.add_applied(applied)])

    def _reject(self, topic: str, error: InvalidInput) -> None:
        self.rejections.reject(topic, error.kind, str(error))
        self.status.inputs_rejected += 1

    def _publish(self, transitions: list) -> None:
        """The samples ``transitions`` complete, in one batch."""
        batch = []
        for transition in transitions:
            self.status.transitions += 1
            index = transition.start.stamp // self.period_ns
            if not in_sampled_window(index, self.stride, self.window.steps):
                continue
            values = self._values(transition)
            try:
                samples = self.window.add(index, values, transition.reason)
            except ValueError as error:   # the same states and command sent twice
                self._reject(topics.JOINT_STATES, InvalidInput('duplicate', str(error)))
                continue
            batch += [self._sample(sample) for sample in samples
                      if sample.index % self.stride == 0]
        if batch:
            self.sample_pub.publish(self.wire.encode_samples(batch[-1]['next_stamp'], batch))

    def _values(self, transition: Transition):
        """The transition's sample values, None if it is unusable."""
        if not transition.usable:
            return None
        start, end, command = transition.start, transition.end, transition.command
        began = time.perf_counter()
        values = transition_values(self.model, start.q, start.qd, end.q, end.qd,
                                   command.qdd_desired, command.compensation, self.period,
                                   command.effort if transition.stale else None)
        self.status.estimate_time_us = (time.perf_counter() - began) * 1e6
        return values

    def _sample(self, sample: Sample) -> dict:
        """The fields of the sample of the window ending at ``sample.index`` (Wire.encode_samples)."""
        fields = {'header.stamp': (sample.index - sample.steps + 1) * self.period_ns,
                  'next_stamp': (sample.index + 1) * self.period_ns}
        self.status.samples_published += 1
        if not sample.usable:
            self.status.samples_unusable += 1
            return {**fields, 'unusable_reason': sample.reason}
        values = sample.values
        return {**fields, 'q': values.q, 'qd': values.qd, 'qdd_desired': values.qdd_desired,
                'qdd_gramian': values.qdd_gramian, 'compensation': values.compensation,
                'target': values.target}

    def _publish_status(self, stamp: int) -> None:
        self.status.header = Header(stamp=time_msg(stamp))
        reasons = sorted(self.pairer.dropped)
        self.status.drop_reasons = reasons
        self.status.drop_counts = [self.pairer.dropped[r] for r in reasons]
        self.status_pub.publish(self.status)


def main(args=None) -> None:
    sys.exit(run_node(DatasetNode, args))
