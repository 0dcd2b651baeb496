"""reference: what the arm is asked to do, at every step, and over the MPC's horizon.

By default the paper's task (fl_mpc.reference.SinusoidalReference.paper_task: joints 1-6 sinusoids
within the limits, joint 7 at rest). A trajectory_msgs/JointTrajectory received on
``/fl/reference_trajectory`` replaces it (times relative to its header stamp; a zero stamp means
"from now"), interpolated by fl_mpc.reference.TrajectoryReference.

It follows the plant's throttled states (``/joint_states_throttle``, one every MPC period; their
stamps only, the states are not used): at each, t_j, it publishes ``/fl/reference``
(sensor_msgs/JointState: desired position and velocity) for every plant step since the state
before, up to t_j, so that a bag holds what was demanded at every step while the node wakes at
the MPC's rate; at every multiple of ``preview_period`` it publishes ``/fl/reference_preview``
(fl_msgs/ReferencePreview: the reference at t + i T_p, i = 0 … preview_points − 1) for the
MPC's next tick t = t_j + T_p, one period ahead (and at the first state, for t_j too): the MPC
then has the preview of a tick when its state comes. Published on the state instead, in realtime
it came behind the work the state starts beside the loop (1.9 / 7.4 / 26 ms p50 / p90 / p99 after
the state), and so did the plan. A trajectory received applies from the preview after the next.
Remapped to ``/joint_states`` it does the same one step at a time.
"""

import sys

import numpy as np
from fl_msgs.msg import ReferencePreview
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from fl_learning import qos, topics
from fl_learning.conversions import stamp_ns, to_numpy
from fl_learning.node_runtime import ConfigurationError, run_node
from fl_learning.parameters import declare
from fl_learning.rejections import RejectionCounter
from fl_learning.robot_description import nominal_model
from fl_learning.intra_process import create_publisher, create_subscription
from fl_learning.validation import InvalidInput
from fl_learning.input_bounds import InputBounds
from fl_learning.wire import Wire
from fl_mpc.preview import PreviewWindow
from fl_mpc.reference import SinusoidalReference, TrajectoryReference
from fl_mpc.settings import PlannerSettings


class ReferenceNode(Node):

    def __init__(self) -> None:
        super().__init__('reference')
        task = declare(self, 'task', 'paper', 'default reference: the paper task, or a custom '
                       'sinusoid set by the three parameters below', choices=('paper', 'sinusoid'))
        initial = declare(self, 'initial', [], 'sinusoid: q0 per joint [rad]', array_type=float)
        amplitude = declare(self, 'amplitude', [], 'sinusoid: A per joint [rad]', array_type=float)
        frequency = declare(self, 'frequency', [], 'sinusoid: f per joint [Hz]', array_type=float)
        defaults = PlannerSettings()
        self.preview_period_ns = round(1e9 * declare(
            self, 'preview_period', 1.0 / defaults.rate, 'spacing of the preview points = MPC '
            'period [s]', (1e-4, 1.0)))
        self.preview_points = declare(self, 'preview_points', defaults.preview_points, 'points per '
                                      'preview (must cover the MPC horizon plus its one-period '
                                      'pipeline)', (2, 10000))
        self.period_ns = round(1e9 / declare(self, 'rate', 1000.0, 'plant steps per second of sim '
                                             'time [Hz]: one demand per step', (10.0, 10000.0)))
        model = nominal_model(self)
        self.names = list(model.joint_names)
        self.limits = model.limits
        self.wire = Wire(self.names, self.preview_points, InputBounds.from_limits(model.limits))
        try:
            self.reference = (SinusoidalReference.paper_task() if task == 'paper'
                              else SinusoidalReference(np.array(initial), np.array(amplitude),
                                                       np.array(frequency)))
            if self.reference.n_joints != model.n:
                raise ValueError(f'the reference has {self.reference.n_joints} joints, the robot {model.n}')
            self.reference.check_within(self.limits.position_lower, self.limits.position_upper,
                                        self.limits.velocity)
        except ValueError as error:
            raise ConfigurationError(f'reference task {task!r}: {error}') from error
        self.rejections = RejectionCounter(self.get_logger().warning)
        self.last_stamp = -1
        self.last_preview = -1   # the tick of the newest preview sent
        self.reference_pub = create_publisher(self, JointState, topics.REFERENCE, qos.LOOP)
        self.preview_pub = create_publisher(self, ReferencePreview, topics.REFERENCE_PREVIEW, qos.LOOP)
        self.create_subscription(JointTrajectory, topics.REFERENCE_TRAJECTORY, self._on_trajectory,
                                 qos.COMMAND_INPUT)
        # control path: the MPC plans from its previews (in a busy realtime loop, behind the
        # dataset's work the reference ran up to 16 ms late, a tick's preview after its state)
        create_subscription(self, JointState, topics.JOINT_STATES_THROTTLE, self._on_state,
                            qos.LOOP, control_path=True)
        self.get_logger().info(f'reference ready: {task} task, preview {self.preview_points} '
                               f'points every {self.preview_period_ns * 1e-6:g} ms')

    def _on_state(self, data: bytes) -> None:
        try:   # only the stamp is used, but a malformed state must not set the clock of demands
            stamp = self.wire.read_state(data).stamp
        except InvalidInput as error:
            return self.rejections.reject(topics.JOINT_STATES_THROTTLE, error.kind, str(error))
        if stamp <= self.last_stamp:
            return  # a repeated or old step: the demand for it is out already
        first = stamp if self.last_stamp < 0 else self.last_stamp + self.period_ns
        self.last_stamp = stamp
        steps = range(first, stamp + 1, self.period_ns)
        q, qd = self.reference.preview(np.array(steps) * 1e-9)   # the demands, in one evaluation
        for step, q_step, qd_step in zip(steps, q, qd):
            self.reference_pub.publish(self.wire.encode_reference(step, q_step, qd_step))
        if stamp % self.preview_period_ns == 0:
            first = (stamp if self.last_preview < 0
                     else max(stamp, self.last_preview + self.preview_period_ns))
            for tick in range(first, stamp + 2 * self.preview_period_ns, self.preview_period_ns):
                window = PreviewWindow.sample(self.reference, tick, self.preview_period_ns,
                                              self.preview_points)
                self.preview_pub.publish(self.wire.encode_preview(tick, self.preview_period_ns,
                                                                  window.q, window.qd))
                self.last_preview = tick

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            reference = trajectory_reference(msg, self.names, self.limits, max(self.last_stamp, 0))
        except ValueError as error:
            self.rejections.reject(topics.REFERENCE_TRAJECTORY, 'invalid', str(error))
            return
        self.reference = reference
        self.get_logger().info(f'new reference: {len(msg.points)} waypoints from '
                               f'{reference.start:.3f} s to {reference.end:.3f} s')


def trajectory_reference(msg: JointTrajectory, names: list, limits, now_ns: int) -> TrajectoryReference:
    """A TrajectoryReference from a JointTrajectory in any joint order, checked against the limits.

    :raises ValueError: on missing joints, empty or inconsistent points, positions outside the
        position limits, or times that do not increase.
    """
    if sorted(msg.joint_names) != sorted(names) or len(msg.joint_names) != len(names):
        raise ValueError(f'joint_names {list(msg.joint_names)} must be a permutation of {names}')
    if len(msg.points) < 2:
        raise ValueError(f'need at least 2 points, got {len(msg.points)}')
    order = [list(msg.joint_names).index(name) for name in names]
    start = stamp_ns(msg.header.stamp) or now_ns
    times = np.array([start * 1e-9 + p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                      for p in msg.points])
    positions = np.array([to_numpy(p.positions) for p in msg.points])
    if positions.shape != (len(msg.points), len(names)):
        raise ValueError(f'every point needs {len(names)} positions')
    positions = positions[:, order]
    low = positions < limits.position_lower
    high = positions > limits.position_upper
    if low.any() or high.any():
        point, joint = np.argwhere(low | high)[0]
        raise ValueError(f'point {point} puts {names[joint]} at {positions[point, joint]:.4f} rad, '
                         f'outside [{limits.position_lower[joint]:.4f}, {limits.position_upper[joint]:.4f}]')
    velocities = None
    if all(len(p.velocities) == len(names) for p in msg.points):
        velocities = np.array([to_numpy(p.velocities) for p in msg.points])[:, order]
    return TrajectoryReference(times, positions, velocities)


def main(args=None) -> None:
    sys.exit(run_node(ReferenceNode, args))
