"""Malformed messages for every topic a graph node subscribes to: NaN, wrong length, wrong names,
and finite but absurd values (1e200, beyond every physical bound: fl_learning.input_bounds).

Each is a well-formed ROS message that validation must refuse; stamps lie on the plant's grid
inside the run, so only validation keeps them out. Shared by the injecting process
(publish_malformed.py) and the test that checks they were refused (test_graph.py).
"""

import math
from typing import Dict, List, Tuple

from builtin_interfaces.msg import Duration, Time
from fl_msgs.msg import (AccelerationCommand, AppliedCommand, AppliedCommandBatch, KernelExpansion,
                         LearningSample, LearningSampleBatch, MismatchModel, ReferencePreview,
                         TorqueCommand)
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

JOINTS = tuple(f'iiwa_joint_{i}' for i in range(1, 8))
KINDS = ('nan', 'length', 'names', 'absurd')
STAMP = Time(sec=0, nanosec=500_000_000)
PREVIEW_POINTS = 25


def _values(kind: str, size: int = len(JOINTS)) -> List[float]:
    values = [0.1] * size
    if kind == 'nan':
        values[0] = math.nan
    if kind == 'absurd':
        values[0] = 1e200
    if kind == 'length':
        values = values[:-1]
    return values


def _names(kind: str) -> List[str]:
    """The arm's joints, or (``names``) ones of another arm: the last renamed, the rest swapped."""
    if kind != 'names':
        return list(JOINTS)
    return [JOINTS[1], JOINTS[0], *JOINTS[2:-1], 'other_joint_7']


def _header() -> Header:
    return Header(stamp=STAMP)


def joint_state(kind: str) -> JointState:
    return JointState(header=_header(), name=_names(kind), position=_values(kind),
                      velocity=_values(kind), effort=_values(kind))


def torque_command(kind: str) -> TorqueCommand:
    return TorqueCommand(header=_header(), name=_names(kind), effort=_values(kind),
                         effort_nominal=_values(kind), compensation=_values(kind),
                         qdd_desired=_values(kind))


def acceleration_command(kind: str) -> AccelerationCommand:
    return AccelerationCommand(header=_header(), valid_from=STAMP,
                               valid_for=Duration(nanosec=5_000_000), name=_names(kind),
                               qdd_desired=_values(kind),
                               qdd_following=_values(kind, 2 * len(JOINTS)))


def applied_commands(kind: str) -> AppliedCommandBatch:
    """A step of the drive's report; its absurd kind has both a 1e200 value and a command
    answering a state 1000 s later."""
    command_stamp = Time(sec=STAMP.sec + 1000) if kind == 'absurd' else STAMP
    step = AppliedCommand(header=_header(), name=_names(kind), command_stamp=command_stamp,
                          fresh=True, **{field: _values(kind) for field in (
                              'position', 'velocity', 'position_next', 'velocity_next',
                              'qdd_desired', 'compensation', 'effort')})
    return AppliedCommandBatch(header=_header(), steps=[step])


def learning_samples(kind: str) -> LearningSampleBatch:
    sample = LearningSample(header=_header(), next_stamp=Time(nanosec=501_000_000),
                            name=_names(kind), q=_values(kind), qd=_values(kind),
                            qdd_desired=_values(kind), qdd_gramian=_values(kind),
                            compensation=_values(kind), target=_values(kind), usable=True)
    return LearningSampleBatch(header=_header(), samples=[sample])


def mismatch_model(kind: str) -> MismatchModel:
    """A one-point model of the arm (3 n inputs, no friction features) made invalid by ``kind``.
    A model's numbers have no physical bound of their own (its prediction is checked where it is
    used, fl_learning.controller): its absurd kind is its NaN one."""
    kind = 'nan' if kind == 'absurd' else kind
    n = len(JOINTS)
    weights = _values(kind, n)
    term = KernelExpansion(dim=3 * n, signal_variance=[1.0] * n, length_scales=[1.0] * (3 * n * n),
                           points=[0.0] * (3 * n), weights=weights)
    return MismatchModel(header=_header(), valid_from=STAMP, valid_for=Duration(nanosec=10_000_000),
                         name=_names(kind), input_scales=[1.0] * (3 * n), output_scales=[1.0] * n,
                         terms=[term])


def reference_preview(kind: str) -> ReferencePreview:
    size = PREVIEW_POINTS * len(JOINTS)
    return ReferencePreview(header=_header(), name=_names(kind), period=Duration(nanosec=1_000_000),
                            positions=_values(kind, size), velocities=_values(kind, size))


def reference_trajectory(kind: str) -> JointTrajectory:
    points = [JointTrajectoryPoint(positions=_values(kind), velocities=_values(kind),
                                   time_from_start=Duration(sec=seconds)) for seconds in (1, 2)]
    return JointTrajectory(joint_names=_names(kind), points=points)


# topic -> (message type, builder of the malformed message of a kind, nodes that subscribe)
MALFORMED: Dict[str, Tuple[type, object, Tuple[str, ...]]] = {
    '/joint_states': (JointState, joint_state, ('controller',)),
    '/joint_states_throttle': (JointState, joint_state, ('mpc', 'reference')),
    '/fl/torque_command': (TorqueCommand, torque_command, ('plant',)),
    '/fl_sim/applied_command': (AppliedCommandBatch, applied_commands, ('dataset',)),
    '/fl/acceleration_command': (AccelerationCommand, acceleration_command, ('controller',)),
    '/fl/samples': (LearningSampleBatch, learning_samples, ('learner',)),
    '/fl/mismatch_model': (MismatchModel, mismatch_model, ('controller',)),
    '/fl/reference_preview': (ReferencePreview, reference_preview, ('mpc',)),
    '/fl/reference_trajectory': (JointTrajectory, reference_trajectory, ('reference',)),
}
