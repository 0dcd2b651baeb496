"""dataset: learning samples (eq. 12) from consecutive states, without any torque measurement.

Takes what the drive did over each step (``/fl_sim/applied_command``, in the plant's batches):
the states x_k, x_{k+1} it measured and the command it applied between them (its q̈_d and f,
which in realtime may answer an older state; fl_learning.transitions). From each transition it
reconstructs q̈_g,k with the controllability Gramian (fl_learning.gramian), forms
Y_k = M̂(q_k)(q̈_d,k − q̈_g,k) + f_k and publishes on ``/fl/samples`` the sample ending at
step k: the mean over the last ``sample_window`` N transitions (fl_learning.sample_window;
N = 1: the paper's X = (q_k, q̇_k, q̈_g,k)), stamped with its window [t_{k−N+1}, t_{k+1}]. The
samples a batch completes go out together, in one LearningSampleBatch. No per-step message
reaches the node, so it runs beside the 1 kHz loop (with the learner, fl_graph's default
layout), not in its process.

The learner learns from every ``learn_stride``-th sample (fl_learning.learning), so only those
are made: the samples ending at a step e ≡ 0 (mod ``learn_stride``), from the transitions of
their windows; the others' transitions are counted but not computed. Each of those samples is
published, usable or not (a saturated step, a hold command), so that the learner in lockstep can
wait for sample k without guessing; its ``learn_stride`` must divide the learner's (fl_graph
gives both the same). Unusable transitions, and steps whose report never came, are counted by
reason and reported on ``/fl/dataset_status``.
"""

import sys
import time
from collections import Counter
from typing import List, Optional

from fl_msgs.msg import AppliedCommandBatch, DatasetStatus, LearningSampleBatch
from rclpy.node import Node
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
from fl_learning.transitions import MISSING, Applied
from fl_learning.validation import InvalidInput
from fl_learning.input_bounds import InputBounds
from fl_learning.wire import Wire


class DatasetNode(Node):

    def __init__(self) -> None:
        super().__init__('dataset')
        rate = declare(self, 'rate', 1000.0, 'plant steps per second of sim time [Hz]',
                       (10.0, 10000.0))
        window = declare(self, 'sample_window', LearningSettings().sample_window, 'transitions '
                         'averaged into one sample (1: two consecutive states, the paper)', (1, 100))
        self.stride = declare(self, 'learn_stride', LearningSettings().stride, 'make the samples '
                              'ending at every n-th step only, those the learner learns from (a '
                              "divisor of the learner's learn_stride)", (1, 1000))
        self.status_period_ns = round(1e9 * declare(self, 'status_period', 0.1,
                                                    'DatasetStatus period [sim s]', (0.001, 10.0)))
        self.model: RobotModel = nominal_model(self)
        self.names = list(self.model.joint_names)
        self.wire = Wire(self.names, bounds=InputBounds.from_limits(self.model.limits))
        self.period_ns = round(1e9 / rate)
        self.period = self.period_ns * 1e-9
        self.window = SampleWindow(window, window)   # the steps come in order
        self.unusable: Counter = Counter()   # unusable transitions by reason
        self.last_step: Optional[int] = None   # index of the newest step reported
        self.rejections = RejectionCounter(self.get_logger().warning)
        self.status = DatasetStatus()
        self.next_status = 0   # [ns] the stamp of the next status report

        self.sample_pub = create_publisher(self, LearningSampleBatch, topics.SAMPLES, qos.LOOP)
        self.status_pub = create_publisher(self, DatasetStatus, topics.DATASET_STATUS, qos.STATUS)
        create_subscription(self, AppliedCommandBatch, topics.APPLIED_COMMAND, self._on_applied,
                            qos.LOOP)
        self.get_logger().info(f'dataset ready: {self.model.n} joints, T = {self.period * 1e3:g} ms, '
                               f'{window} transition(s) per sample, one every {self.stride} steps')

    def _on_applied(self, data: bytes) -> None:
        try:
            steps = self.wire.read_applied(data)
        except InvalidInput as error:
            return self._reject(topics.APPLIED_COMMAND, error)
        self._publish(steps)
        stamp = steps[-1].stamp if steps else -1
        if stamp >= self.next_status:
            self._publish_status(stamp)

    def _reject(self, topic: str, error: InvalidInput) -> None:
        self.rejections.reject(topic, error.kind, str(error))
        self.status.inputs_rejected += 1

    def _publish(self, steps: List[Applied]) -> None:
        """The samples ``steps`` complete, in one batch."""
        batch = []
        for step in steps:
            self.status.transitions += 1
            index = step.stamp // self.period_ns
            if self.last_step is not None and index > self.last_step + 1:
                self.unusable[MISSING] += index - self.last_step - 1   # a report lost
            self.last_step = index if self.last_step is None else max(self.last_step, index)
            if not in_sampled_window(index, self.stride, self.window.steps):
                continue
            reason = step.unusable_reason
            if reason is not None:
                self.unusable[reason] += 1
            try:
                samples = self.window.add(index, None if reason else self._values(step), reason)
            except ValueError as error:   # the same step sent twice
                self._reject(topics.APPLIED_COMMAND, InvalidInput('duplicate', str(error)))
                continue
            batch += [self._sample(sample) for sample in samples
                      if sample.index % self.stride == 0]
        if batch:
            self.sample_pub.publish(self.wire.encode_samples(batch[-1]['next_stamp'], batch))

    def _values(self, step: Applied):
        """The sample values of a usable step's transition."""
        began = time.perf_counter()
        values = transition_values(self.model, step.q, step.qd, step.q_next, step.qd_next,
                                   step.qdd_desired, step.compensation, self.period,
                                   step.effort if step.stale else None)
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
        self.next_status = (stamp // self.status_period_ns + 1) * self.status_period_ns
        self.status.header = Header(stamp=time_msg(stamp))
        reasons = sorted(self.unusable)
        self.status.drop_reasons = reasons
        self.status.drop_counts = [self.unusable[r] for r in reasons]
        self.status_pub.publish(self.status)


def main(args=None) -> None:
    sys.exit(run_node(DatasetNode, args))
