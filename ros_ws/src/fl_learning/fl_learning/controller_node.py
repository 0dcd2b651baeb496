"""controller: the FL law with online GP compensation (fl_learning.controller) at the plant rate.

Answers every ``/joint_states`` message with one ``/fl/torque_command`` (stamp = the state's):
τ_k = M̂ q̈_d,k + η̂ + f_k, with q̈_d,k from the ``/fl/acceleration_command`` valid at t_k and
f_k from the GP, which learns from ``/fl/samples`` with a fixed delay (fl_learning.controller).

Lockstep: before answering x_k it waits (``peer_timeout``) for the acceleration command valid at
t_k and for the samples the step may use; a missing peer stops the node with an error naming it.
Realtime: it answers at once with the newest acceleration command and the samples it has.
Hyperparameter fits run in a worker process and take effect at a fixed sample count (lockstep)
or when done (realtime), never in the 1 kHz path (fl_learning.fit_scheduler).

Services: ``~/set_learning`` (std_srvs/SetBool: learning and compensation on/off), ``~/reset``
(std_srvs/Trigger: forget the learned model), ``~/save_model`` (std_srvs/Trigger: write the model
to ``save_path``). ``model_file`` loads a saved model at start.
"""

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Dict, Optional, Tuple

import numpy as np
from fl_msgs.msg import AccelerationCommand, LearnerStatus, LearningSample, TorqueCommand
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import SetBool, Trigger

from fl_learning import qos, topics
from fl_learning.controller import SPARSE_CAPACITY, LearningSettings, build_controller
from fl_learning.conversions import time_msg, to_field
from fl_learning.fit_worker import FitWorker
from fl_learning.gp import OnlineLearner
from fl_learning.gp.learner import CHANGE_RESPONSES
from fl_learning.node_runtime import ConfigurationError, Watchdog, run_node
from fl_learning.parameters import declare
from fl_learning.rejections import RejectionCounter
from fl_learning.robot_description import nominal_model
from fl_learning.validation import InvalidInput
from fl_learning.wire import Wire


class ControllerNode(Node):

    def __init__(self) -> None:
        super().__init__('controller')
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep: wait for the planned '
                            'acceleration and due samples; realtime: never wait',
                            choices=('lockstep', 'realtime'))
        settings = self._settings()
        learning = declare(self, 'learning', True, 'learn and compensate from the start '
                           '(~/set_learning switches it)', read_only=False)
        self.peer_timeout = declare(self, 'peer_timeout', 30.0, 'lockstep: wall seconds to wait '
                                    'for a planned acceleration or a due sample', (0.01, 3600.0))
        self.save_path = declare(self, 'save_path', 'fl_gp_model.npz', 'file ~/save_model writes',
                                 read_only=False)
        model_file = declare(self, 'model_file', '', 'saved model to start from (empty: none)')
        worker = declare(self, 'fit_worker', 'process', 'where hyperparameter fits run',
                         choices=('process', 'thread'))
        self.status_period_ns = round(1e9 * declare(self, 'status_period', 0.1,
                                                    'LearnerStatus period [sim s]', (0.001, 10.0)))
        self.model = nominal_model(self)
        self.names = list(self.model.joint_names)
        self.n = self.model.n
        self.wire = Wire(self.names)
        self.period_ns = round(1e9 / settings.rate)
        self.gp = settings.gp
        self.fit_executor = None
        learner = None
        if model_file and settings.gp != 'none':
            try:
                learner = OnlineLearner.load(model_file)
            except (OSError, ValueError) as error:
                raise ConfigurationError(f'model_file {model_file!r}: {error}') from error
            if learner.n_joints != self.model.n:
                raise ConfigurationError(f'model_file has {learner.n_joints} joints, the robot '
                                         f'{self.model.n}')
        if settings.gp != 'none':
            self.fit_executor = FitWorker() if worker == 'process' else ThreadPoolExecutor(1)
        lockstep = self.mode == 'lockstep'
        try:
            self.core = build_controller(self.model, settings, self.fit_executor,
                                         blocking=lockstep, in_order=lockstep, learner=learner)
        except ValueError as error:   # a combination the ranges alone do not exclude
            raise ConfigurationError(f'learning parameters: {error}') from error
        self._set_learning(learning and self.core.learner is not None)

        self.rejections = RejectionCounter(self.get_logger().warning)
        self.plans: Dict[int, Tuple[int, np.ndarray]] = {}   # valid_from -> (valid_for, q̈_d)
        self.plan_stamps: Dict[int, int] = {}                # valid_from -> command stamp
        self.states: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
        self.samples_received = 0
        self.samples_rejected = 0
        self.predict_times, self.update_times = [], []
        self.last_predict_us = 0.0
        self.last_plan: Optional[Tuple[int, np.ndarray]] = None
        self.last_answered = -1

        self.command_pub = self.create_publisher(TorqueCommand, topics.TORQUE_COMMAND, qos.LOOP)
        self.status_pub = self.create_publisher(LearnerStatus, topics.LEARNER_STATUS, qos.STATUS)
        self.create_service(SetBool, '~/set_learning', self._on_set_learning)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/save_model', self._on_save)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, qos.LOOP, raw=True)
        self.create_subscription(AccelerationCommand, topics.ACCELERATION_COMMAND, self._on_plan,
                                 qos.LOOP, raw=True)
        self.create_subscription(LearningSample, topics.SAMPLES, self._on_sample, qos.LOOP, raw=True)
        self.watchdog = Watchdog(self.peer_timeout)
        learner = self.core.learner
        self.get_logger().info(
            f'controller ready: {self.n} joints, {self.mode}, gp {settings.gp}'
            f'{f" (capacity {learner.model.capacity})" if learner else ""}, sample delay '
            f'{settings.sample_delay}, stride {settings.stride}, learning '
            f'{"on" if self.core.learning else "off"}')

    def _settings(self) -> LearningSettings:
        """The learning settings from the parameters (defaults: LearningSettings)."""
        d = LearningSettings()
        return LearningSettings(
            gp=declare(self, 'gp', d.gp, "compensation model: sparse (bounded cost), exact (the "
                       "paper's GP) or none (nominal FL)", choices=('sparse', 'exact', 'none')),
            capacity=declare(self, 'capacity', d.capacity, 'most points the GP keeps (0: '
                             f"{SPARSE_CAPACITY} for sparse, the exact GP's default)", (0, 100000)),
            forgetting_rate=declare(self, 'forgetting_rate', d.forgetting_rate, "the sparse GP's "
                                    'directional forgetting δ per sample (0: keep everything)',
                                    (0.0, 0.5)),
            novelty_threshold=declare(self, 'novelty_threshold', d.novelty_threshold, 'the '
                                      'sparse GP adds x as a point when max_j γ_j(x) / σ_f,j² '
                                      'exceeds this', (0.0, 0.99)),
            sample_delay=declare(self, 'sample_delay', d.sample_delay, 'sample k is absorbed '
                                 'before the command of step k + sample_delay', (1, 1000)),
            stride=declare(self, 'learn_stride', d.stride, 'learn from every n-th sample', (1, 1000)),
            rate=declare(self, 'rate', d.rate, 'plant steps per second of sim time [Hz]',
                         (10.0, 10000.0)),
            first_fit_at=declare(self, 'first_fit_at', d.first_fit_at, 'sim seconds of learning '
                                 'before the first hyperparameter fit (0: never)', (0.0, 1e6)),
            refit_every=declare(self, 'refit_every', d.refit_every, 'sim seconds of learning '
                                'between fits (0: no refits)', (0.0, 1e6)),
            fit_window=declare(self, 'fit_window', d.fit_window, 'sim seconds of samples '
                               'retained for fits', (0.01, 1e6)),
            fit_apply_delay=declare(self, 'fit_apply_delay', d.fit_apply_delay, 'sim seconds from '
                                    'the start of a fit to its result taking effect (lockstep '
                                    'waits for it then)', (0.0, 1e6)),
            max_fits=declare(self, 'max_fits', d.max_fits, 'hyperparameter fits the schedule may '
                             'start (0: no limit; each costs seconds of CPU)', (0, 10**6)),
            acceleration_scale=declare(self, 'acceleration_scale', d.acceleration_scale,
                                       'GP input scale of q̈ [rad/s²]', (1e-3, 1e4)),
            change_ratio=declare(self, 'change_ratio', d.change_ratio, 'a change of the dynamics '
                                 '(e.g. a payload) is detected when a joint\'s short-term '
                                 'residual RMS exceeds this times its running RMS; then a fit on '
                                 'the samples since the change (0: off)', (0.0, 1e3)),
            change_fit_after=declare(self, 'change_fit_after', d.change_fit_after, 'sim seconds '
                                     'of learning after a detected change before its fit',
                                     (1e-3, 1e3)),
            velocity_feature_width=declare(self, 'velocity_feature_width',
                                           d.velocity_feature_width, 'w [rad/s] of the GP '
                                           'inputs tanh(q̇_j / w) added to (q, q̇, q̈) for friction '
                                           '(0: off)', (0.0, 100.0)),
            hand_over=declare(self, 'hand_over', d.hand_over, "a fit's rebuilt model catches up "
                              'on the samples since its snapshot before it replaces the model in '
                              'use (false: it replaces it at once and catches up while in use)'),
            change_response=declare(self, 'change_response', d.change_response, 'after a detected '
                                    'change of the dynamics: replace (the model, by one fitted on '
                                    'the samples since) or residual (keep it, learn the difference)',
                                    choices=CHANGE_RESPONSES))

    # -- input ------------------------------------------------------------------------------

    def _on_state(self, data: bytes) -> None:
        try:
            state = self.wire.read_state(data)
        except InvalidInput as error:
            return self.rejections.reject(topics.JOINT_STATES, error.kind, str(error))
        if state.stamp > self.last_answered:   # a state is answered once
            self.states[state.stamp] = (state.q, state.qd)
            self._answer_ready()

    def _on_plan(self, data: bytes) -> None:
        try:
            plan = self.wire.read_plan(data)
        except InvalidInput as error:
            return self.rejections.reject(topics.ACCELERATION_COMMAND, error.kind, str(error))
        self.plans[plan.valid_from] = (plan.valid_for, plan.qdd)
        self.plan_stamps[plan.valid_from] = plan.stamp
        self._answer_ready()

    def _on_sample(self, data: bytes) -> None:
        self.samples_received += 1
        try:
            sample = self.wire.read_sample(data)
        except InvalidInput as error:
            self.samples_rejected += 1
            return self.rejections.reject(topics.SAMPLES, error.kind, str(error))
        # A sample is indexed by the last step of its window: complete once x_{k+1} is measured.
        self.core.queue(sample.next_stamp // self.period_ns - 1, sample.x, sample.y, sample.usable)
        self._answer_ready()
        # Absorb now what the next command may use, while the plant integrates (off the path).
        if self.last_answered >= 0 and self.core.absorb_through(
                self.last_answered // self.period_ns + 1 - self.core.sample_delay):
            self.update_times.append(self.core.update_time_us)

    # -- services ---------------------------------------------------------------------------

    def _set_learning(self, enabled: bool) -> None:
        self.core.learning = self.core.compensation = enabled and self.core.learner is not None

    def _on_set_learning(self, request, response):
        if self.core.learner is None:
            response.success, response.message = False, 'gp is none: nothing to learn'
            return response
        self._set_learning(request.data)
        response.success = True
        response.message = f'learning and compensation {"on" if request.data else "off"}'
        self.get_logger().info(response.message)
        return response

    def _on_reset(self, request, response):
        self.core.reset()
        response.success, response.message = True, 'learned model cleared'
        self.get_logger().info(response.message)
        return response

    def _on_save(self, request, response):
        if self.core.learner is None:
            response.success, response.message = False, 'gp is none: no model to save'
            return response
        try:
            self.core.learner.save(self.save_path)
            response.success, response.message = True, f'model saved to {self.save_path}'
        except (OSError, ValueError) as error:
            response.success, response.message = False, f'cannot save to {self.save_path}: {error}'
        self.get_logger().info(response.message)
        return response

    # -- loop -------------------------------------------------------------------------------

    def _answer_ready(self) -> None:
        """Answer pending states, oldest first (lockstep) or only the newest (realtime), as far
        as what each needs has arrived; otherwise note what is missing for the watchdog."""
        while self.states:
            stamp = min(self.states) if self.mode == 'lockstep' else max(self.states)
            plan = self._plan_at(stamp)
            if self.mode == 'lockstep':
                k = stamp // self.period_ns
                if plan is None:
                    return self.watchdog.waiting(lambda: self._missing_plan(stamp))
                if self.core.missing_sample(k) is not None:
                    return self.watchdog.waiting(lambda: self._missing_sample(k))
            elif plan is None:   # realtime, nothing valid yet: the last plan, or zero acceleration
                plan = self.last_plan or (0, np.zeros(self.n))
            self.watchdog.satisfied()
            self.last_plan = plan
            self._answer(stamp, plan)

    def _answer(self, stamp: int, plan: Tuple[int, np.ndarray]) -> None:
        """Compute and publish the command answering the state at ``stamp``."""
        k = stamp // self.period_ns
        q, qd = self.states.pop(stamp)
        self.last_answered = stamp
        if self.mode == 'realtime':
            self.states = {s: x for s, x in self.states.items() if s > stamp}
        self.core.prepare(k)
        began = time.perf_counter()
        step = self.core.command(q, qd, plan[1])
        self.command_pub.publish(self.wire.encode_torque(
            header__stamp=stamp, effort=step.torque.tau, effort_nominal=step.torque.tau_nominal,
            compensation=step.compensation, qdd_desired=plan[1], acceleration_stamp=plan[0],
            samples_absorbed=self.core.learner.counters.absorbed if self.core.learner else 0,
            compute_time_us=(time.perf_counter() - began) * 1e6))
        self.predict_times.append(step.predict_time_us)
        # Off the critical path: absorb what the next step may use while the plant integrates.
        if self.core.absorb_through(k + 1 - self.core.sample_delay):
            self.update_times.append(self.core.update_time_us)
        if stamp % self.status_period_ns == 0:
            self._publish_status(stamp)

    def _plan_at(self, stamp: int) -> Optional[Tuple[int, np.ndarray]]:
        """(command stamp, q̈_d) of the acceleration command valid at ``stamp``, if received."""
        for valid_from in sorted(self.plans, reverse=True):
            valid_for, qdd = self.plans[valid_from]
            if valid_from <= stamp < valid_from + valid_for:
                self.plans = {v: p for v, p in self.plans.items() if v >= valid_from}
                return self.plan_stamps[valid_from], qdd
        return None

    def _missing_plan(self, stamp: int) -> str:
        return (f'no acceleration command valid at t = {stamp * 1e-9:.3f} s on '
                f'{topics.ACCELERATION_COMMAND} (publishers: '
                f'{self._publisher_names(topics.ACCELERATION_COMMAND)})')

    def _missing_sample(self, k: int) -> str:
        missing = self.core.missing_sample(k)
        return (f'no learning sample for t = {(missing or 0) * self.period_ns * 1e-9:.3f} s on '
                f'{topics.SAMPLES} (publishers: {self._publisher_names(topics.SAMPLES)})')

    def check(self) -> None:
        if self.mode == 'lockstep':
            self.watchdog.check()

    def destroy_node(self) -> None:
        if isinstance(self.fit_executor, FitWorker):
            if self.fit_executor.stop():
                self.get_logger().warning('the fit worker was still alive 1 s after SIGTERM; killed')
        elif self.fit_executor is not None:
            self.fit_executor.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()

    def _publisher_names(self, topic: str) -> list:
        return [i.node_name for i in self.get_publishers_info_by_topic(topic)] or ['none']

    def _publish_status(self, stamp: int) -> None:
        learner = self.core.learner
        status = LearnerStatus(
            header=Header(stamp=time_msg(stamp)), model=self.gp, name=self.names,
            samples_received=self.samples_received,
            samples_rejected=self.samples_rejected + (learner.counters.rejected if learner else 0),
            learning_enabled=self.core.learning, compensation_enabled=self.core.compensation,
            predict_time_us=self.predict_times[-1] if self.predict_times else 0.0,
            update_time_us=self.core.update_time_us,
            predict_time_us_p99=_p99(self.predict_times), update_time_us_p99=_p99(self.update_times),
            inputs_rejected=self.rejections.total - self.samples_rejected,
            last_rejection=self.rejections.last_reason or (learner.last_reason if learner else ''))
        if learner is not None:
            status.active_set_size = learner.model.size
            status.active_set_capacity = learner.model.capacity
            status.samples_absorbed = learner.counters.absorbed
            status.hyperparameter_fits = learner.counters.fits
            status.residual_rms = to_field(learner.residual_rms)
            status.target_rms = to_field(self.core.target_rms)
        self.status_pub.publish(status)
        self.predict_times, self.update_times = [], []


def _p99(values: list) -> float:
    return float(np.percentile(values, 99)) if values else 0.0


def main(args=None) -> None:
    sys.exit(run_node(ControllerNode, args))
