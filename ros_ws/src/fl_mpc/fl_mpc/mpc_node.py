"""mpc: 200 Hz (sim time) linear MPC on the feedback-linearized arm (fl_mpc.mpc, fl_mpc.pipeline).

At every state stamped on a multiple of the MPC period T, t_j, it plans from x_j and the reference
preview stamped t_j and publishes ``/fl/acceleration_command`` valid over [t_j + L T,
t_j + (L+1) T) (pipelined ``lead`` L periods ahead: 1 in lockstep, 2 in realtime, where the plan
must also reach the controller in time; fl_mpc.pipeline), followed by the plan's other rows, one
per period after it (``qdd_following``: what a controller goes on with while a newer plan is
late). The first tick also publishes the committed initial input from t_j: zero acceleration
over the lead, status INITIAL, followed by the first plan.

It takes the plant's throttled states, ``/joint_states_throttle`` (sensor_msgs/JointState every
MPC period): the node wakes at its own rate, not the plant's. Remapped to a 1 kHz
``/joint_states`` (a robot without a throttled topic) it works the same: it reads each
message's stamp from its CDR bytes and decodes (and validates) only the states it plans from. In lockstep it waits for the preview of its tick
(``peer_timeout``, then an error naming the reference topic); in realtime it takes its inputs
newest-first (a history of one: a planner that fell behind skips to the present instead of
working through a backlog; the previews, which come a tick ahead, all), plans from the newest
tick it has the preview of within
``solve_budget`` of wall time (a plan that would come too late to be used is worth less than
the previous plan advanced, fl_mpc.pipeline) and counts the ticks it skipped.
"""

import sys
import time
from typing import Dict

import numpy as np
from fl_msgs.msg import AccelerationCommand, ReferencePreview
from rclpy.node import Node
from sensor_msgs.msg import JointState

from fl_learning import qos, topics
from fl_learning.cdr import leading_stamp_ns
from fl_learning.node_runtime import ConfigurationError, Watchdog, run_node
from fl_learning.parameters import declare
from fl_learning.rejections import RejectionCounter
from fl_learning.robot_description import nominal_model
from fl_learning.intra_process import create_publisher, create_subscription
from fl_learning.transitions import State
from fl_learning.validation import InvalidInput
from fl_learning.input_bounds import InputBounds
from fl_learning.wire import Wire
from fl_mpc.pipeline import PlanStatus
from fl_mpc.preview import PreviewWindow
from fl_mpc.qp import MpcWeights
from fl_mpc.settings import PlannerSettings, build_planner


class MpcNode(Node):

    def __init__(self) -> None:
        super().__init__('mpc')
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep: wait for the preview of every '
                            'tick; realtime: plan from the newest tick', choices=('lockstep', 'realtime'))
        settings = planner_settings(self, realtime=self.mode == 'realtime')
        self.solve_budget_ns = round(1e9 * declare(
            self, 'solve_budget', 0.5 / settings.rate, 'realtime: wall seconds a plan may take; '
            'the joints not solved by then fall back (the previous plan advanced) and go on '
            'from their iterate at the next tick (default half a period)', (1e-4, 1.0)))
        self.peer_timeout = declare(self, 'peer_timeout', 30.0, 'lockstep: wall seconds to wait '
                                    'for the preview of a tick', (0.01, 3600.0))
        model = nominal_model(self)
        self.names = list(model.joint_names)
        self.wire = Wire(self.names, settings.preview_points,   # the fast path of its messages
                         InputBounds.from_limits(model.limits), plan_rows=settings.horizon - 1)
        self.period_ns, self.lead = settings.period_ns, settings.lead
        try:
            self.planner = build_planner(model.limits, settings)
        except ValueError as error:
            raise ConfigurationError(str(error)) from error
        self.rejections = RejectionCounter(self.get_logger().warning)
        self.ticks: Dict[int, State] = {}   # stamp -> the state of a planning tick
        self.previews: Dict[int, PreviewWindow] = {}
        self.first_tick = True
        self.last_tick = -1
        self.skipped = 0
        self.command_pub = create_publisher(self, AccelerationCommand, topics.ACCELERATION_COMMAND,
                                                 qos.LOOP)
        states = qos.newest_only(qos.LOOP) if self.mode == 'realtime' else qos.LOOP
        create_subscription(self, JointState, topics.JOINT_STATES_THROTTLE, self._on_state, states)
        # all previews: the one of the next tick comes a tick ahead, with the current one's
        create_subscription(self, ReferencePreview, topics.REFERENCE_PREVIEW, self._on_preview,
                            qos.LOOP)
        self.watchdog = Watchdog(self.peer_timeout)
        self.get_logger().info(f'mpc ready: {settings.rate:g} Hz, horizon {settings.horizon}, '
                               f'|q̈_d| ≤ {settings.acceleration_limit:g} rad/s², {self.mode}')

    def _on_state(self, data: bytes) -> None:
        stamp = leading_stamp_ns(data)
        if stamp is None:
            return self.rejections.reject(topics.JOINT_STATES_THROTTLE, 'encoding',
                                          'unreadable stamp')
        if stamp % self.period_ns == 0 and stamp > self.last_tick:
            try:   # validated on arrival: a bad message never displaces the tick's real state
                self.ticks[stamp] = self.wire.read_state(data)
            except InvalidInput as error:
                return self.rejections.reject(topics.JOINT_STATES_THROTTLE, error.kind, str(error))
            self._plan_ready()

    def _on_preview(self, data: bytes) -> None:
        try:
            preview = self.wire.read_preview(data)
        except InvalidInput as error:
            return self.rejections.reject(topics.REFERENCE_PREVIEW, error.kind, str(error))
        self.previews[preview.stamp] = PreviewWindow(preview.stamp, preview.period, preview.q,
                                                     preview.qd)
        self._plan_ready()

    def _plan_ready(self) -> None:
        """Plan every tick whose preview is in: oldest first, each waited for (lockstep), or the
        newest whose preview is in (realtime; older ticks are skipped: waiting for the newest
        tick's preview never ends while the reference runs behind the states)."""
        while self.ticks:
            if self.mode == 'lockstep':
                stamp = min(self.ticks)
                if stamp not in self.previews:
                    self.watchdog.waiting(lambda: self._missing_preview(stamp))
                    return
            else:
                ready = [s for s in self.ticks if s in self.previews]
                if not ready:
                    return
                stamp = max(ready)
            self.watchdog.satisfied()
            self._plan_tick(stamp)

    def _missing_preview(self, stamp: int) -> str:
        publishers = [i.node_name for i in self.get_publishers_info_by_topic(topics.REFERENCE_PREVIEW)]
        return (f'no preview for t = {stamp * 1e-9:.3f} s on {topics.REFERENCE_PREVIEW} '
                f'(publishers: {publishers or "none"})')

    def check(self) -> None:
        if self.mode == 'lockstep':
            self.watchdog.check()

    def _plan_tick(self, stamp: int) -> None:
        state = self.ticks.pop(stamp)
        window = self.previews.pop(stamp)
        self.last_tick = stamp
        self.skipped += sum(1 for s in self.ticks if s < stamp)
        self.ticks = {s: d for s, d in self.ticks.items() if s > stamp}
        self.previews = {s: w for s, w in self.previews.items() if s > stamp}
        # The first solve starts cold and has no deadline; its plan goes out with the initial
        # input, so that a controller answering x_0 has the next period's plan as well.
        deadline = (time.perf_counter_ns() + self.solve_budget_ns
                    if self.mode == 'realtime' and not self.first_tick else None)
        command = self.planner.plan(stamp * 1e-9, state.q, state.qd, window.lookup, deadline)
        if self.first_tick:   # the committed initial input over the lead, then the first plan
            self.first_tick = False
            rows = np.vstack([self.planner.committed, command.plan])
            self._publish(stamp, stamp, rows[0], rows[1:len(command.plan)], PlanStatus.INITIAL,
                          0.0, 0)
        self._publish(stamp, stamp + self.lead * self.period_ns, command.qdd, command.plan[1:],
                      command.status, command.solve_time_us, command.iterations)

    def _publish(self, stamp: int, valid_from: int, qdd: np.ndarray, following: np.ndarray,
                 status: int, solve_time_us: float, iterations: int) -> None:
        self.command_pub.publish(self.wire.encode_plan(
            header__stamp=stamp, valid_from=valid_from, valid_for=self.period_ns, qdd_desired=qdd,
            qdd_following=following.ravel(), solve_time_us=solve_time_us, status=int(status),
            iterations=iterations))
        if status in (PlanStatus.FALLBACK, PlanStatus.FAILED):
            self.rejections.reject('mpc', PlanStatus(status).name.lower(),
                                   f'plan for t = {valid_from * 1e-9:.3f} s: {PlanStatus(status).name}')

    def _publisher_names(self, topic: str) -> list:
        return [i.node_name for i in self.get_publishers_info_by_topic(topic)] or ['none']


def planner_settings(node: Node, realtime: bool = False) -> PlannerSettings:
    """The planner settings from the node's parameters (defaults: PlannerSettings; in realtime
    a lead of 2 periods)."""
    d = PlannerSettings()
    weights = MpcWeights(**{
        name: declare(node, f'weights.{name}', float(getattr(d.weights, name)),
                      f'MPC cost weight {name} (fl_mpc.qp.MpcWeights)', (0.0, 1e12))
        for name in d.weights.__dataclass_fields__})
    return PlannerSettings(
        rate=declare(node, 'rate', d.rate, 'planning rate [Hz of sim time]', (1.0, 1000.0)),
        horizon=declare(node, 'horizon', d.horizon, 'prediction horizon N [steps]', (1, 200)),
        lead=declare(node, 'lead', 2 if realtime else d.lead, 'periods from the state a plan is '
                     'computed from to its first period (fl_mpc.pipeline; realtime default 2: the '
                     'plan has a period more to reach the controller)', (1, 10)),
        weights=weights,
        acceleration_limit=declare(node, 'acceleration_limit', d.acceleration_limit, 'hard bound '
                                   '|q̈_d| [rad/s²], eq. 28; large enough to counter the '
                                   'acceleration errors a 20 % mismatch causes at the light wrist '
                                   'joints before learning', (0.01, 10000.0)),
        limit_margin=declare(node, 'limit_margin', d.limit_margin, 'fraction of the URDF position '
                             'range and velocity limit kept free by the soft bounds', (0.0, 0.9)))


def main(args=None) -> None:
    sys.exit(run_node(MpcNode, args))
