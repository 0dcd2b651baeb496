"""The loop's messages on the wire, for one robot: encode to CDR bytes, decode and validate.

Every 1 kHz message of the graph goes through here (fl_learning.fixed_layout explains why): a
node publishes the bytes of ``Wire.encode_*`` and subscribes with ``raw=True``, then reads a
message with ``Wire.read_*``, which validates it exactly as a deserialized message would be
(joint names, lengths, finiteness) and raises :class:`fl_learning.validation.InvalidInput` with a
reason otherwise. The fast path is taken when the bytes have the expected layout; any other
message (other joint names, another length) is deserialized by rclpy and checked field by field,
so a bad publisher is refused with the same reasons either way.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from fl_msgs.msg import (AccelerationCommand, AppliedCommand, GroundTruth, LearningSample,
                         ReferencePreview, TorqueCommand)
from sensor_msgs.msg import JointState

from fl_learning.conversions import stamp_ns
from fl_learning.fixed_layout import FixedLayout
from fl_learning.transitions import Applied, State
from fl_learning.validation import InvalidInput, finite_vector, same_names


@dataclass(frozen=True)
class TorqueReading:
    stamp: int            # stamp of the state it answers [ns]
    effort: np.ndarray    # τ [N m]
    qdd_desired: np.ndarray
    compensation: np.ndarray


@dataclass(frozen=True)
class SampleReading:
    stamp: int            # start of the sample's window [ns]
    next_stamp: int       # its end, t_{k+1} for the sample ending at step k [ns]
    usable: bool
    x: Optional[np.ndarray]   # (q, q̇, q̈_g), (3n,); None when unusable
    y: Optional[np.ndarray]   # Y (n,) [N m]; None when unusable


@dataclass(frozen=True)
class PlanReading:
    stamp: int
    valid_from: int
    valid_for: int
    qdd: np.ndarray


@dataclass(frozen=True)
class PreviewReading:
    stamp: int
    period: int
    q: np.ndarray         # (points, n)
    qd: np.ndarray


class Wire:
    """Codecs of the graph's loop messages for a robot with joints ``names`` (module docstring).

    :param preview_points: points of a reference preview (its fixed length).
    """

    def __init__(self, names: Sequence[str], preview_points: int = 1) -> None:
        self.names = list(names)
        n = self.n = len(self.names)
        zeros = [0.0] * n
        self.joint_state = FixedLayout(
            JointState(name=self.names, position=zeros, velocity=zeros, effort=zeros),
            ['header.stamp', 'position', 'velocity', 'effort'])
        self.reference = FixedLayout(JointState(name=self.names, position=zeros, velocity=zeros),
                                     ['header.stamp', 'position', 'velocity'])
        self.torque_command = FixedLayout(
            TorqueCommand(name=self.names, effort=zeros, effort_nominal=zeros,
                          compensation=zeros, qdd_desired=zeros),
            ['header.stamp', 'effort', 'effort_nominal', 'compensation', 'qdd_desired',
             'acceleration_stamp', 'samples_absorbed', 'compute_time_us'])
        self.sample = FixedLayout(
            LearningSample(name=self.names, q=zeros, qd=zeros, qdd_desired=zeros,
                           qdd_gramian=zeros, compensation=zeros, target=zeros, usable=True),
            ['header.stamp', 'next_stamp', 'q', 'qd', 'qdd_desired', 'qdd_gramian',
             'compensation', 'target'])
        self.applied = FixedLayout(AppliedCommand(), ['header.stamp', 'command_stamp', 'hold', 'fresh',
                                                      'saturated'])
        self.ground_truth = FixedLayout(
            GroundTruth(name=self.names, qdd_mean=zeros, qdd_start=zeros, mismatch_torque=zeros,
                        position=zeros, velocity=zeros, effort=zeros, friction_torque=zeros),
            ['header.stamp', 'qdd_mean', 'qdd_start', 'mismatch_torque', 'position', 'velocity',
             'effort', 'friction_torque', 'payload_attached'])
        self.plan = FixedLayout(AccelerationCommand(name=self.names, qdd_desired=zeros),
                                ['header.stamp', 'valid_from', 'valid_for', 'qdd_desired',
                                 'solve_time_us', 'status', 'iterations'])
        self.preview_points = preview_points
        flat = [0.0] * (n * preview_points)
        self.preview = FixedLayout(ReferencePreview(name=self.names, positions=flat, velocities=flat),
                                   ['header.stamp', 'period', 'positions', 'velocities'])

    # -- encoders (keyword arguments are the message's fields; see FixedLayout.encode) ---------

    def encode_state(self, stamp: int, q, qd, effort) -> bytes:
        return self.joint_state.encode(header__stamp=stamp, position=q, velocity=qd, effort=effort)

    def encode_reference(self, stamp: int, q, qd) -> bytes:
        return self.reference.encode(header__stamp=stamp, position=q, velocity=qd)

    def encode_torque(self, **fields) -> bytes:
        return self.torque_command.encode(**fields)

    def encode_sample(self, **fields) -> bytes:
        return self.sample.encode(**fields)

    def encode_applied(self, stamp: int, command_stamp: Optional[int], fresh: bool,
                       saturated: bool) -> bytes:
        """``command_stamp`` None: the hold command was applied."""
        return self.applied.encode(header__stamp=stamp, command_stamp=command_stamp or 0,
                                   hold=command_stamp is None, fresh=fresh, saturated=saturated)

    def encode_ground_truth(self, **fields) -> bytes:
        return self.ground_truth.encode(**fields)

    def encode_plan(self, **fields) -> bytes:
        return self.plan.encode(**fields)

    def encode_preview(self, stamp: int, period: int, q: np.ndarray, qd: np.ndarray) -> bytes:
        return self.preview.encode(header__stamp=stamp, period=period, positions=q.ravel(),
                                   velocities=qd.ravel())

    # -- validated readers -------------------------------------------------------------------

    def read_state(self, data: bytes) -> State:
        values, msg = self.joint_state.read(data)
        if msg is not None:
            same_names('JointState.name', msg.name, self.names)
            values = {'header.stamp': stamp_ns(msg.header.stamp), 'position': msg.position,
                      'velocity': msg.velocity}
        return State(values['header.stamp'],
                     finite_vector('JointState.position', values['position'], self.n),
                     finite_vector('JointState.velocity', values['velocity'], self.n))

    def read_torque(self, data: bytes) -> TorqueReading:
        values, msg = self.torque_command.read(data)
        if msg is not None:
            same_names('TorqueCommand.name', msg.name, self.names)
            values = {'header.stamp': stamp_ns(msg.header.stamp), 'effort': msg.effort,
                      'qdd_desired': msg.qdd_desired, 'compensation': msg.compensation}
        return TorqueReading(values['header.stamp'],
                             finite_vector('TorqueCommand.effort', values['effort'], self.n),
                             finite_vector('TorqueCommand.qdd_desired', values['qdd_desired'], self.n),
                             finite_vector('TorqueCommand.compensation', values['compensation'], self.n))

    def read_sample(self, data: bytes) -> SampleReading:
        values, msg = self.sample.read(data)
        if msg is not None:
            values = {'header.stamp': stamp_ns(msg.header.stamp), 'next_stamp': stamp_ns(msg.next_stamp),
                      'usable': msg.usable}
            if msg.usable:
                same_names('LearningSample.name', msg.name, self.names)
                values.update(q=msg.q, qd=msg.qd, qdd_gramian=msg.qdd_gramian, target=msg.target)
        stamp, next_stamp = values['header.stamp'], values['next_stamp']
        if next_stamp <= stamp:
            raise InvalidInput('duration', f'next_stamp must be after the stamp, got {next_stamp} <= '
                               f'{stamp} ns')
        if not values.get('usable', True):   # the fast path decodes usable samples only
            return SampleReading(stamp, next_stamp, False, None, None)
        x = np.concatenate([finite_vector('LearningSample.q', values['q'], self.n),
                            finite_vector('LearningSample.qd', values['qd'], self.n),
                            finite_vector('LearningSample.qdd_gramian', values['qdd_gramian'], self.n)])
        return SampleReading(stamp, next_stamp, True, x,
                             finite_vector('LearningSample.target', values['target'], self.n))

    def read_applied(self, data: bytes) -> Applied:
        values, msg = self.applied.read(data)
        if msg is not None:
            values = {'header.stamp': stamp_ns(msg.header.stamp),
                      'command_stamp': stamp_ns(msg.command_stamp), 'hold': msg.hold,
                      'saturated': msg.saturated}
        return Applied(values['header.stamp'],
                       None if values['hold'] else values['command_stamp'],
                       bool(values['saturated']))

    def read_plan(self, data: bytes) -> PlanReading:
        values, msg = self.plan.read(data)
        if msg is not None:
            same_names('AccelerationCommand.name', msg.name, self.names)
            values = {'header.stamp': stamp_ns(msg.header.stamp),
                      'valid_from': stamp_ns(msg.valid_from), 'valid_for': stamp_ns(msg.valid_for),
                      'qdd_desired': msg.qdd_desired}
        if values['valid_for'] <= 0:
            raise InvalidInput('duration', f'valid_for must be > 0, got {values["valid_for"]} ns')
        return PlanReading(values['header.stamp'], values['valid_from'], values['valid_for'],
                           finite_vector('AccelerationCommand.qdd_desired', values['qdd_desired'], self.n))

    def read_preview(self, data: bytes) -> PreviewReading:
        """A preview of any number of points (the fast path: ``preview_points``)."""
        values, msg = self.preview.read(data)
        if msg is not None:
            same_names('ReferencePreview.name', msg.name, self.names)
            values = {'header.stamp': stamp_ns(msg.header.stamp), 'period': stamp_ns(msg.period),
                      'positions': msg.positions, 'velocities': msg.velocities}
        if values['period'] <= 0:
            raise InvalidInput('duration', f'period must be > 0, got {values["period"]} ns')
        points = len(values['positions']) // self.n
        if points < 1:
            raise InvalidInput('length', f'ReferencePreview has {len(values["positions"])} positions '
                               f'for {self.n} joints')
        size, shape = points * self.n, (points, self.n)
        return PreviewReading(
            values['header.stamp'], values['period'],
            finite_vector('ReferencePreview.positions', values['positions'], size).reshape(shape),
            finite_vector('ReferencePreview.velocities', values['velocities'], size).reshape(shape))
