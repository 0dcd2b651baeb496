"""controller: the FL law with the learned compensation (fl_learning.controller) at the plant rate.

Answers every ``/joint_states`` message with one ``/fl/torque_command`` (stamp = the state's):
τ_k = M̂ q̈_d,k + η̂ + f_k, with q̈_d,k from the ``/fl/acceleration_command`` valid at t_k and f_k
from the ``/fl/mismatch_model`` version valid at t_k (the learner's, beside the control path:
fl_learning.learning). Per state that is one RNEA pass and one O(M) evaluation of f.

Lockstep: before answering x_k it waits (``peer_timeout``) for the acceleration command and, with
``compensation`` on, the model version valid at t_k; a missing peer stops the node with an error
naming it. Realtime: it answers the newest state at once with the newest model version it has
and the newest acceleration command that has begun; when its period has ended (the MPC late), it
goes on with the command's following rows, the plan's q̈_d for the periods after (a plan is a
function of time, fl_mpc.pipeline), up to ``max_plan_age`` after the first period ended and as
far as the plan reaches; with none such it answers no state until one comes (the newest then)
and the plant,
missing a fresh command, holds the arm (fl_sim.plant_node). It takes the states newest-first (a
history of one).

Every input is validated against the arm's physical bounds (fl_learning.input_bounds), and no
torque that is not finite or beyond 10x the effort limits is sent: the command goes out without
its compensation, or as nominal gravity, counted (ControllerStatus.commands_replaced) and logged
(fl_learning.controller).

Service ``~/set_compensation`` (std_srvs/SetBool): add f, or command nominal FL (eq. 6).
"""

import sys
import time
from typing import Dict, List, Optional, Tuple

import numpy as np
from fl_msgs.msg import AccelerationCommand, ControllerStatus, MismatchModel, TorqueCommand
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import SetBool

from fl_learning import qos, topics
from fl_learning.controller import CompensatedFL
from fl_learning.conversions import time_msg
from fl_learning.node_runtime import Watchdog, run_node
from fl_learning.parameters import declare
from fl_learning.rejections import RejectionCounter
from fl_learning.robot_description import nominal_model
from fl_learning.intra_process import create_publisher, create_subscription
from fl_learning.model_points import PointsReceiver
from fl_learning.validation import InvalidInput
from fl_learning.input_bounds import InputBounds
from fl_learning.wire import ModelReading, PlanReading, Wire


class ControllerNode(Node):

    def __init__(self) -> None:
        super().__init__('controller')
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep: wait for the planned '
                            'acceleration and the model version of each state; realtime: never '
                            'wait', choices=('lockstep', 'realtime'))
        compensation = declare(self, 'compensation', True, 'add the learned f from '
                               f'{topics.MISMATCH_MODEL} (false: nominal FL; '
                               '~/set_compensation switches it)')
        self.peer_timeout = declare(self, 'peer_timeout', 30.0, 'lockstep: wall seconds to wait '
                                    'for a planned acceleration or a model version',
                                    (0.01, 3600.0))
        self.max_plan_age_ns = round(1e9 * declare(
            self, 'max_plan_age', 0.025, 'realtime: sim seconds after its first period ended that '
            'an acceleration command is still followed, through its following rows (none such: '
            'no command, the plant holds)', (0.0, 1.0)))
        self.status_period_ns = round(1e9 * declare(self, 'status_period', 0.1,
                                                    'ControllerStatus period [sim s]',
                                                    (0.001, 10.0)))
        self.model = nominal_model(self)
        self.names = list(self.model.joint_names)
        self.n = self.model.n
        self.wire = Wire(self.names, bounds=InputBounds.from_limits(self.model.limits))
        self.core = CompensatedFL(self.model, effort_bound=self.wire.bounds.effort)
        self.model_points = PointsReceiver()   # the points versions refer to
        self.core.compensation = compensation

        self.rejections = RejectionCounter(self.get_logger().warning)
        self.fallbacks = RejectionCounter(self.get_logger().error)   # its own unsafe torques
        self.plans: Dict[int, PlanReading] = {}               # valid_from -> command
        self.versions: Dict[int, ModelReading] = {}          # valid_from -> model version
        self.states: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
        self.predict_times: List[float] = []
        self.last_answered = -1
        self.unplanned = -1                                  # realtime: last state without plan
        self.version: Optional[ModelReading] = None          # in use
        self.status = ControllerStatus(mode=self.mode)

        realtime = self.mode == 'realtime'
        self.command_pub = create_publisher(self, TorqueCommand, topics.TORQUE_COMMAND, qos.LOOP)
        self.status_pub = create_publisher(self, ControllerStatus, topics.CONTROLLER_STATUS,
                                                qos.STATUS)
        self.create_service(SetBool, '~/set_compensation', self._on_set_compensation)
        create_subscription(self, JointState, topics.JOINT_STATES, self._on_state,
                            qos.newest_only(qos.LOOP) if realtime else qos.LOOP,
                            control_path=realtime)
        create_subscription(self, AccelerationCommand, topics.ACCELERATION_COMMAND, self._on_plan,
                            qos.LOOP)
        create_subscription(self, MismatchModel, topics.MISMATCH_MODEL, self._on_model,
                            qos.newest_only(qos.MODEL) if realtime else qos.LOOP)
        self.watchdog = Watchdog(self.peer_timeout)
        self.get_logger().info(f'controller ready: {self.n} joints, {self.mode}, compensation '
                               f'{"on" if compensation else "off"}')

    # -- input ------------------------------------------------------------------------------

    def _on_state(self, data: bytes) -> None:
        try:
            state = self.wire.read_state(data)
        except InvalidInput as error:
            return self._reject(topics.JOINT_STATES, error)
        if state.stamp > self.last_answered:   # a state is answered once
            self.states[state.stamp] = (state.q, state.qd)
            self._answer_ready()

    def _on_plan(self, data: bytes) -> None:
        try:
            plan = self.wire.read_plan(data)
        except InvalidInput as error:
            return self._reject(topics.ACCELERATION_COMMAND, error)
        self.plans[plan.valid_from] = plan
        self._answer_ready()

    def _on_model(self, data: bytes) -> None:
        try:
            version = self.wire.read_model(data, self.model_points)
        except InvalidInput as error:
            return self._reject(topics.MISMATCH_MODEL, error)
        self.status.model_versions_received += 1
        self.versions[version.valid_from] = version
        self._answer_ready()

    def _reject(self, topic: str, error: InvalidInput) -> None:
        self.rejections.reject(topic, error.kind, str(error))
        self.status.inputs_rejected += 1
        self.status.last_rejection = self.rejections.last_reason

    def _on_set_compensation(self, request, response):
        self.core.compensation = request.data
        response.success = True
        response.message = f'compensation {"on" if request.data else "off (nominal FL)"}'
        self.get_logger().info(response.message)
        return response

    # -- loop -------------------------------------------------------------------------------

    def _answer_ready(self) -> None:
        """Answer pending states, oldest first (lockstep) or only the newest (realtime), as far
        as what each needs has arrived; otherwise note what is missing for the watchdog."""
        while self.states:
            if self.mode == 'lockstep':
                stamp = min(self.states)
                plan = self._plan_at(stamp)
                if plan is None:
                    return self.watchdog.waiting(lambda: self._missing('acceleration command',
                                                                       topics.ACCELERATION_COMMAND,
                                                                       stamp))
                version = self._version_at(stamp) if self.core.compensation else self.version
                if self.core.compensation and version is None:
                    return self.watchdog.waiting(lambda: self._missing('model version',
                                                                       topics.MISMATCH_MODEL, stamp))
            else:   # realtime: the newest of everything
                stamp = max(self.states)
                plan = self._newest_plan(stamp)
                version = self._newest_version()
                if plan is None:   # kept, newest only, for a plan that may still come
                    self.states = {stamp: self.states[stamp]}
                    if stamp != self.unplanned:
                        self.unplanned = stamp
                        self.status.states_without_plan += 1
                    return
            self.watchdog.satisfied()
            self.version = version
            self._answer(stamp, plan)

    def _answer(self, stamp: int, plan: Tuple[int, np.ndarray]) -> None:
        """Compute and publish the command answering the state at ``stamp``."""
        q, qd = self.states.pop(stamp)
        self.last_answered = stamp
        if self.mode == 'realtime':
            self.states.clear()   # what is older than the newest state is not worth answering
        began = time.perf_counter()
        self.core.compensator = None if self.version is None else self.version.model
        step = self.core.command(q, qd, plan[1])
        if step.fallback:
            self.fallbacks.reject('the computed torque', 'unsafe', step.fallback)
            self.status.commands_replaced += 1
        self.command_pub.publish(self.wire.encode_torque(
            header__stamp=stamp, effort=step.torque.tau, effort_nominal=step.torque.tau_nominal,
            compensation=step.compensation, qdd_desired=plan[1], acceleration_stamp=plan[0],
            model_version=self.version.version if self.version is not None else 0,
            compute_time_us=(time.perf_counter() - began) * 1e6))
        self.status.commands_published += 1
        self.predict_times.append(step.predict_time_us)
        if stamp % self.status_period_ns == 0:
            self._publish_status(stamp)

    def _plan_at(self, stamp: int) -> Optional[Tuple[int, np.ndarray]]:
        """(command stamp, q̈_d) of the acceleration command valid at ``stamp``, if received."""
        for valid_from in sorted(self.plans, reverse=True):
            plan = self.plans[valid_from]
            if valid_from <= stamp < valid_from + plan.valid_for:
                self.plans = {v: p for v, p in self.plans.items() if v >= valid_from}
                return plan.stamp, plan.qdd
        return None

    def _newest_plan(self, stamp: int) -> Optional[Tuple[int, np.ndarray]]:
        """Realtime: (command stamp, q̈_d at ``stamp``) of the newest acceleration command begun
        by ``stamp`` (older ones are forgotten): its first row, else the following row of the
        period ``stamp`` is in if that is at most ``max_plan_age`` after the first ended."""
        begun = [valid_from for valid_from in self.plans if valid_from <= stamp]
        if not begun:
            return None
        valid_from = max(begun)
        self.plans = {v: p for v, p in self.plans.items() if v >= valid_from}
        plan = self.plans[valid_from]
        row = (stamp - valid_from) // plan.valid_for
        if row == 0:
            return plan.stamp, plan.qdd
        ended = valid_from + plan.valid_for
        if row > len(plan.following) or stamp - ended > self.max_plan_age_ns:
            return None
        self.status.commands_on_ended_plan += 1
        return plan.stamp, plan.following[row - 1]

    def _version_at(self, stamp: int) -> Optional[ModelReading]:
        """The model version valid at ``stamp``, if received (older ones are forgotten)."""
        for valid_from in sorted(self.versions, reverse=True):
            version = self.versions[valid_from]
            if valid_from <= stamp < valid_from + version.valid_for:
                self.versions = {v: m for v, m in self.versions.items() if v >= valid_from}
                return version
        return None

    def _newest_version(self) -> Optional[ModelReading]:
        """Realtime: the newest model version received (kept until a newer one arrives)."""
        if self.versions:
            newest = max(self.versions.values(), key=lambda version: version.version)
            self.versions = {newest.valid_from: newest}
            return newest
        return self.version

    def _missing(self, what: str, topic: str, stamp: int) -> str:
        publishers = [i.node_name for i in self.get_publishers_info_by_topic(topic)] or ['none']
        return (f'no {what} valid at t = {stamp * 1e-9:.3f} s on {topic} (publishers: '
                f'{publishers})')

    def check(self) -> None:
        if self.mode == 'lockstep':
            self.watchdog.check()

    def _publish_status(self, stamp: int) -> None:
        status = self.status
        status.header = Header(stamp=time_msg(stamp))
        status.compensation_enabled = self.core.compensation
        status.model_version = self.version.version if self.version is not None else 0
        status.model_points = self.version.model.points if self.version is not None else 0
        status.predict_time_us = self.predict_times[-1] if self.predict_times else 0.0
        status.predict_time_us_p99 = (float(np.percentile(self.predict_times, 99))
                                      if self.predict_times else 0.0)
        self.status_pub.publish(status)
        self.predict_times = []


def main(args=None) -> None:
    sys.exit(run_node(ControllerNode, args))
