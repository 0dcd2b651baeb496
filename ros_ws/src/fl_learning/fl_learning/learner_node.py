"""learner: the online GP beside the control path; samples in, model versions out.

Takes the dataset's ``/fl/samples`` (LearningSampleBatch), learns from them (fl_learning.learning:
every ``learn_stride``-th sample, hyperparameter fits in a worker process) and publishes
``/fl/mismatch_model`` (MismatchModel): a version of the learned f every ``model_period``, valid
``model_delay`` after its last sample, which the controller evaluates at every step. Version 0
(nothing learned, or the ``model_file`` loaded) goes out at start.

Lockstep: samples are learnt in index order as they arrive (usable or not, every one comes),
and version j goes out as soon as every sample it learns from is in, so the versions are a
function of the data. Realtime: what has arrived is learnt, and the newest version due goes out.

Services: ``~/set_learning`` (std_srvs/SetBool: learn from new samples, or keep the model as it
is), ``~/reset`` (std_srvs/Trigger: forget the learned model), ``~/save_model``
(std_srvs/Trigger: write it to ``save_path``).
"""

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import List

import numpy as np
from fl_msgs.msg import LearnerStatus, LearningSampleBatch, MismatchModel
from rclpy.node import Node
from std_msgs.msg import Header
from std_srvs.srv import SetBool, Trigger

from fl_learning import qos, topics
from fl_learning.conversions import time_msg, to_field
from fl_learning.fit_worker import NICE, FitWorker
from fl_learning.gp import OnlineLearner
from fl_learning.gp.learner import CHANGE_RESPONSES
from fl_learning.learning import ModelVersion
from fl_learning.model_points import PointsSender
from fl_learning.node_runtime import ConfigurationError, run_node
from fl_learning.parameters import declare
from fl_learning.rejections import RejectionCounter
from fl_learning.robot_description import nominal_model
from fl_learning.settings import SPARSE_CAPACITY, LearningSettings, build_learner
from fl_learning.intra_process import create_publisher, create_subscription
from fl_learning.validation import InvalidInput
from fl_learning.input_bounds import InputBounds
from fl_learning.wire import Wire


class LearnerNode(Node):

    def __init__(self) -> None:
        super().__init__('learner')
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep: a version once all its samples '
                            'are in; realtime: the newest after every batch',
                            choices=('lockstep', 'realtime'))
        settings = learning_settings(self)
        learning = declare(self, 'learning', True, 'learn from the start (~/set_learning '
                           'switches it)')
        self.save_path = declare(self, 'save_path', 'fl_gp_model.npz', 'file ~/save_model writes')
        model_file = declare(self, 'model_file', '', 'saved model to start from (empty: none)')
        worker = declare(self, 'fit_worker', 'process', 'where hyperparameter fits run',
                         choices=('process', 'thread'))
        fit_cpus = declare(self, 'fit_cpus', [], "CPUs the fit worker process may run on "
                           "(empty: the learner's)", (0, 1023), array_type=int)
        fit_niceness = declare(self, 'fit_niceness', NICE, 'niceness of the fit worker process '
                               '(19: only what the rest leaves; 0 where the loop and the MPC run '
                               'at real-time priorities)', (0, NICE))
        self.status_period_ns = round(1e9 * declare(self, 'status_period', 0.1,
                                                    'LearnerStatus period [sim s]', (0.001, 10.0)))
        self.model = nominal_model(self)
        self.names = list(self.model.joint_names)
        self.wire = Wire(self.names, bounds=InputBounds.from_limits(self.model.limits))
        self.points = PointsSender()   # a version's unchanged points are not sent again
        self.period_ns = round(1e9 / settings.rate)
        self.gp = settings.gp
        loaded = None
        if model_file:
            try:
                loaded = OnlineLearner.load(model_file)
            except (OSError, ValueError) as error:
                raise ConfigurationError(f'model_file {model_file!r}: {error}') from error
            if loaded.n_joints != self.model.n:
                raise ConfigurationError(f'model_file has {loaded.n_joints} joints, the robot '
                                         f'{self.model.n}')
        try:
            self.fit_executor = (FitWorker(fit_cpus or None, fit_niceness) if worker == 'process'
                                 else ThreadPoolExecutor(1))
        except ValueError as error:
            raise ConfigurationError(f'fit worker: {error}') from error
        lockstep = self.mode == 'lockstep'
        try:
            self.core = build_learner(self.model, settings, self.fit_executor, blocking=lockstep,
                                      in_order=lockstep, learner=loaded)
        except ValueError as error:   # a combination the ranges alone do not exclude
            raise ConfigurationError(f'learning parameters: {error}') from error
        self.core.learning = learning
        self.schedule = self.core.schedule

        self.rejections = RejectionCounter(self.get_logger().warning)
        self.samples_received = 0
        self.samples_rejected = 0
        self.said_missed = False        # a sample waited for never came: logged once
        self.predict_times: List[float] = []
        self.last_x = None              # the newest usable sample's X: where predictions are timed
        self.next_status = 0

        self.model_pub = create_publisher(self, MismatchModel, topics.MISMATCH_MODEL, qos.MODEL)
        self.status_pub = create_publisher(self, LearnerStatus, topics.LEARNER_STATUS, qos.STATUS)
        self.create_service(SetBool, '~/set_learning', self._on_set_learning)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/save_model', self._on_save)
        create_subscription(self, LearningSampleBatch, topics.SAMPLES, self._on_samples, qos.LOOP)
        for version in self.core.ready():   # version 0: nothing learned, or the loaded model
            self._publish(version)
        learner = self.core.learner
        self.get_logger().info(
            f'learner ready: {self.model.n} joints, {self.mode}, gp {settings.gp} (capacity '
            f'{learner.model.capacity}), a version every {self.schedule.period} steps used '
            f'{self.schedule.delay} steps after its last sample, stride {settings.stride}, '
            f'learning {"on" if learning else "off"}'
            f'{f", from {model_file}" if model_file else ""}')

    # -- input ------------------------------------------------------------------------------

    def _on_samples(self, data: bytes) -> None:
        try:
            readings, rejected = self.wire.read_samples(data)
        except InvalidInput as error:
            return self.rejections.reject(topics.SAMPLES, error.kind, str(error))
        for error in rejected:
            self.samples_rejected += 1
            self.rejections.reject(topics.SAMPLES, error.kind, str(error))
        if readings and readings[0].next_stamp >= self.next_status:   # the state before the batch
            self._publish_status(readings[0].next_stamp)
        for sample in readings:
            self.samples_received += 1
            # A sample is indexed by the last step of its window: complete once x_{k+1} is measured.
            index = sample.next_stamp // self.period_ns - 1
            for version in self.core.offer(index, sample.x, sample.y, sample.usable):
                self._publish(version)
            if sample.usable:
                self.last_x = sample.x
        missed = self.core.missed(index) if readings else None
        if missed is not None and not self.said_missed:
            self.said_missed = True
            self.get_logger().error(
                f'sample {missed} never came before sample {index}, and this '
                f'learner waits for it: the dataset makes the samples of every n-th step only (its '
                f'learn_stride must divide this learner\'s, {self.core.stride}), or one was lost')

    def _publish(self, version: ModelVersion) -> None:
        """Send ``version`` (its stamp: the end of the samples it may hold)."""
        period = self.period_ns
        self.model_pub.publish(self.wire.encode_model(
            self.schedule.samples_before(version.index) * period, version.index,
            version.valid_from * period, (version.valid_until - version.valid_from) * period,
            version.samples_absorbed, version.model, self.points))
        if self.last_x is not None:   # what the controller pays to evaluate it
            n, x = self.model.n, self.last_x
            began = time.perf_counter()
            version.model.predict(x[:n], x[n:2 * n], x[2 * n:])
            self.predict_times.append((time.perf_counter() - began) * 1e6)

    # -- services ---------------------------------------------------------------------------

    def _on_set_learning(self, request, response):
        self.core.learning = request.data
        response.success = True
        response.message = f'learning {"on" if request.data else "off"}'
        self.get_logger().info(response.message)
        return response

    def _on_reset(self, request, response):
        self.core.reset()
        response.success, response.message = True, 'learned model cleared'
        self.get_logger().info(response.message)
        return response

    def _on_save(self, request, response):
        try:
            self.core.learner.save(self.save_path)
            response.success, response.message = True, f'model saved to {self.save_path}'
        except (OSError, ValueError) as error:
            response.success, response.message = False, f'cannot save to {self.save_path}: {error}'
        self.get_logger().info(response.message)
        return response

    # -- status -----------------------------------------------------------------------------

    def destroy_node(self) -> None:
        if isinstance(self.fit_executor, FitWorker):
            if self.fit_executor.stop():
                self.get_logger().warning('the fit worker was still alive 1 s after SIGTERM; killed')
        else:
            self.fit_executor.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()

    def _publish_status(self, stamp: int) -> None:
        self.next_status = (stamp // self.status_period_ns + 1) * self.status_period_ns
        learner, updates = self.core.learner, list(self.core.update_times_us)
        self.status_pub.publish(LearnerStatus(
            header=Header(stamp=time_msg(stamp)), model=self.gp, name=self.names,
            samples_received=self.samples_received,
            samples_rejected=self.samples_rejected + learner.counters.rejected,
            learning_enabled=self.core.learning,
            predict_time_us=self.predict_times[-1] if self.predict_times else 0.0,
            update_time_us=updates[-1] if updates else 0.0,
            predict_time_us_p99=_p99(self.predict_times), update_time_us_p99=_p99(updates),
            inputs_rejected=self.rejections.total - self.samples_rejected,
            last_rejection=self.rejections.last_reason or learner.last_reason,
            active_set_size=learner.model.size, active_set_capacity=learner.model.capacity,
            samples_absorbed=learner.counters.absorbed, hyperparameter_fits=learner.counters.fits,
            residual_rms=to_field(learner.residual_rms), target_rms=to_field(self.core.target_rms),
            model_version=self.core.next_version - 1))
        self.predict_times = []
        self.core.update_times_us.clear()


def learning_settings(node: Node) -> LearningSettings:
    """The learning settings from the node's parameters (defaults: LearningSettings)."""
    d = LearningSettings()
    return LearningSettings(
        gp=declare(node, 'gp', d.gp, "the GP: sparse (bounded cost) or exact (the paper's)",
                   choices=('sparse', 'exact')),
        capacity=declare(node, 'capacity', d.capacity, 'most points the GP keeps (0: '
                         f"{SPARSE_CAPACITY} for sparse, the exact GP's default)", (0, 100000)),
        forgetting_rate=declare(node, 'forgetting_rate', d.forgetting_rate, "the sparse GP's "
                                'directional forgetting δ per sample (0: keep everything)',
                                (0.0, 0.5)),
        novelty_threshold=declare(node, 'novelty_threshold', d.novelty_threshold, 'the sparse GP '
                                  'adds x as a point when max_j γ_j(x) / σ_f,j² exceeds this',
                                  (0.0, 0.99)),
        model_period=declare(node, 'model_period', d.model_period, 'sim seconds between model '
                             'versions', (1e-4, 10.0)),
        model_delay=declare(node, 'model_delay', d.model_delay, 'sim seconds from the last '
                            'sample a version may learn from to its first use', (1e-4, 10.0)),
        stride=declare(node, 'learn_stride', d.stride, 'learn from every n-th sample', (1, 1000)),
        rate=declare(node, 'rate', d.rate, 'plant steps per second of sim time [Hz]',
                     (10.0, 10000.0)),
        first_fit_at=declare(node, 'first_fit_at', d.first_fit_at, 'sim seconds of learning '
                             'before the first hyperparameter fit (0: never)', (0.0, 1e6)),
        refit_every=declare(node, 'refit_every', d.refit_every, 'sim seconds of learning between '
                            'fits (0: no refits)', (0.0, 1e6)),
        fit_window=declare(node, 'fit_window', d.fit_window, 'sim seconds of samples retained '
                           'for fits', (0.01, 1e6)),
        fit_apply_delay=declare(node, 'fit_apply_delay', d.fit_apply_delay, 'sim seconds from the '
                                'start of a fit to its result taking effect (lockstep waits for '
                                'it then)', (0.0, 1e6)),
        fit_samples=declare(node, 'fit_samples', d.fit_samples, 'samples a hyperparameter fit '
                            'uses, evenly spaced over its window (its CPU grows as the cube; '
                            'fewer than the default can give hyperparameters that destabilise '
                            'the arm)',
                            (2, 100000)),
        max_fits=declare(node, 'max_fits', d.max_fits, 'hyperparameter fits the schedule may '
                         'start (0: no limit; each costs seconds of CPU)', (0, 10**6)),
        acceleration_scale=declare(node, 'acceleration_scale', d.acceleration_scale,
                                   'GP input scale of q̈ [rad/s²]', (1e-3, 1e4)),
        change_ratio=declare(node, 'change_ratio', d.change_ratio, 'a change of the dynamics '
                             "(e.g. a payload) is detected when a joint's short-term residual "
                             'RMS exceeds this times its running RMS (0: off)', (0.0, 1e3)),
        change_fit_after=declare(node, 'change_fit_after', d.change_fit_after, 'sim seconds of '
                                 'learning after a detected change before its fit', (1e-3, 1e3)),
        velocity_feature_width=declare(node, 'velocity_feature_width', d.velocity_feature_width,
                                       'w [rad/s] of the GP inputs tanh(q̇_j / w) added to '
                                       '(q, q̇, q̈) for friction (0: off)', (0.0, 100.0)),
        hand_over=declare(node, 'hand_over', d.hand_over, "a fit's rebuilt model catches up on "
                          'the samples since its snapshot before it replaces the model in use '
                          '(false: it replaces it at once and catches up while in use)'),
        change_response=declare(node, 'change_response', d.change_response, 'after a detected '
                                'change of the dynamics: replace (the model, by one fitted on '
                                'the samples since) or residual (keep it, learn the difference)',
                                choices=CHANGE_RESPONSES))


def _p99(values: list) -> float:
    return float(np.percentile(values, 99)) if values else 0.0


def main(args=None) -> None:
    sys.exit(run_node(LearnerNode, args))
