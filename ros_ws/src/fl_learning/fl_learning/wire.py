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
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from fl_msgs.msg import (AccelerationCommand, AppliedCommand, AppliedCommandBatch, GroundTruth,
                         GroundTruthBatch, KernelExpansion, LearningSample, LearningSampleBatch,
                         MismatchModel, ReferencePreview, TorqueCommand)
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from fl_learning import gp
from fl_learning.conversions import duration_msg, stamp_ns, time_msg, to_field
from fl_learning.fixed_layout import FixedBatchLayout, FixedLayout
from fl_learning.transitions import Applied, State
from fl_learning.input_bounds import InputBounds
from fl_learning.model_points import PointsReceiver, PointsSender
from fl_learning.validation import InvalidInput, finite_vector, same_names, within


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
class ModelReading:
    """A MismatchModel: version ``version`` of f, for [valid_from, valid_from + valid_for) [ns]."""

    stamp: int
    version: int
    valid_from: int
    valid_for: int
    samples_absorbed: int
    model: gp.PosteriorMean


#: The joint vectors of an AppliedCommand, in its order.
APPLIED_ARRAYS = ('position', 'velocity', 'position_next', 'velocity_next', 'qdd_desired',
                  'compensation', 'effort')

#: Most kernel points a MismatchModel may hold over its terms (a bad one cannot exhaust memory).
MAX_MODEL_POINTS = 100_000
#: Most rows of an acceleration command read on the fast path (fl_mpc's horizon is at most 200).
MAX_PLAN_ROWS = 1000


@dataclass(frozen=True)
class PlanReading:
    stamp: int
    valid_from: int
    valid_for: int
    qdd: np.ndarray
    following: np.ndarray   # (rows, n): the plan's rows after ``qdd``, one per period


@dataclass(frozen=True)
class PreviewReading:
    stamp: int
    period: int
    q: np.ndarray         # (points, n)
    qd: np.ndarray


SAMPLE_FIELDS = ('header.stamp', 'next_stamp', 'q', 'qd', 'qdd_desired', 'qdd_gramian',
                 'compensation', 'target')
"""The fields of a usable LearningSample a batch carries (times in ns, arrays of n)."""


def _read(codec: FixedBatchLayout, data: bytes, name: str):
    """``codec.read``, with bytes rclpy cannot deserialize either refused as ``encoding``."""
    try:
        return codec.read(data)
    except Exception as error:   # rclpy raises several types for bytes of another type
        raise InvalidInput('encoding', f'not a {name}: {error}') from error


class Wire:
    """Codecs of the graph's loop messages for a robot with joints ``names`` (module docstring).

    :param preview_points: points of a reference preview (its fixed length).
    :param plan_rows: rows an acceleration command follows its first one with (the MPC's horizon
        − 1; a reader adopts the count of the last command it read).
    :param bounds: the physical bounds every read field must be within
        (fl_learning.input_bounds); None: finite is enough.
    """

    def __init__(self, names: Sequence[str], preview_points: int = 1,
                 bounds: Optional[InputBounds] = None, plan_rows: int = 0) -> None:
        self.names = list(names)
        n = self.n = len(self.names)
        self.bounds = bounds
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
             'acceleration_stamp', 'model_version', 'compute_time_us'])
        self.samples = FixedBatchLayout(
            LearningSampleBatch, 'samples',
            LearningSample(name=self.names, q=zeros, qd=zeros, qdd_desired=zeros,
                           qdd_gramian=zeros, compensation=zeros, target=zeros, usable=True),
            SAMPLE_FIELDS)
        self.applied = FixedBatchLayout(
            AppliedCommandBatch, 'steps',
            AppliedCommand(name=self.names, **{field: zeros for field in APPLIED_ARRAYS}),
            ['header.stamp', 'command_stamp', 'hold', 'fresh', 'saturated', *APPLIED_ARRAYS])
        self.ground_truth = FixedBatchLayout(
            GroundTruthBatch, 'steps',
            GroundTruth(name=self.names, qdd_mean=zeros, qdd_start=zeros, mismatch_torque=zeros,
                        position=zeros, velocity=zeros, effort=zeros, friction_torque=zeros),
            ['header.stamp', 'qdd_mean', 'qdd_start', 'mismatch_torque', 'position', 'velocity',
             'effort', 'friction_torque', 'payload_attached'])
        self.plan = self._plan_layout(plan_rows)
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

    def encode_samples(self, stamp: int, samples: Sequence[Mapping[str, object]]) -> bytes:
        """A LearningSampleBatch of ``samples``: per sample, the :data:`SAMPLE_FIELDS` by path
        (times in ns), or for an unusable one ``header.stamp``, ``next_stamp`` and
        ``unusable_reason`` (such a batch is built by rclpy: the reason is a string)."""
        if all('unusable_reason' not in sample for sample in samples):
            return self.samples.encode(stamp, samples)
        return serialize_message(LearningSampleBatch(
            header=Header(stamp=time_msg(stamp)),
            samples=[self._sample_message(sample) for sample in samples]))

    def _sample_message(self, sample: Mapping[str, object]) -> LearningSample:
        message = LearningSample(header=Header(stamp=time_msg(sample['header.stamp'])),
                                 next_stamp=time_msg(sample['next_stamp']), name=self.names)
        if 'unusable_reason' in sample:
            message.usable, message.unusable_reason = False, sample['unusable_reason']
            return message
        message.usable = True
        for field in SAMPLE_FIELDS[2:]:
            setattr(message, field, to_field(sample[field]))
        return message

    def encode_applied(self, stamp: int, steps: Sequence[Applied]) -> bytes:
        """An AppliedCommandBatch of ``steps`` (``command_stamp`` None: the hold command), the
        newest at ``stamp``."""
        return self.applied.encode(stamp, [
            {'header.stamp': step.stamp, 'command_stamp': step.command_stamp or 0,
             'hold': step.command_stamp is None, 'fresh': step.fresh, 'saturated': step.saturated,
             'position': step.q, 'velocity': step.qd, 'position_next': step.q_next,
             'velocity_next': step.qd_next, 'qdd_desired': step.qdd_desired,
             'compensation': step.compensation, 'effort': step.effort}
            for step in steps])

    def encode_ground_truth(self, stamp: int, steps: Sequence[Mapping[str, object]]) -> bytes:
        """A GroundTruthBatch of ``steps`` (each: GroundTruth's numeric fields by path)."""
        return self.ground_truth.encode(stamp, steps)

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
                     self._positions('JointState.position', values['position'], self.n),
                     self._vector('JointState.velocity', values['velocity'], 'velocity'))

    def read_torque(self, data: bytes) -> TorqueReading:
        values, msg = self.torque_command.read(data)
        if msg is not None:
            same_names('TorqueCommand.name', msg.name, self.names)
            values = {'header.stamp': stamp_ns(msg.header.stamp), 'effort': msg.effort,
                      'qdd_desired': msg.qdd_desired, 'compensation': msg.compensation}
        return TorqueReading(
            values['header.stamp'], self._vector('TorqueCommand.effort', values['effort'], 'effort'),
            self._vector('TorqueCommand.qdd_desired', values['qdd_desired'], 'acceleration'),
            self._vector('TorqueCommand.compensation', values['compensation'], 'effort'))

    def read_samples(self, data: bytes) -> Tuple[List[SampleReading], List[InvalidInput]]:
        """The samples of a LearningSampleBatch, each validated on its own: (the valid ones in
        the batch's order, why each other one was refused).

        :raises InvalidInput: if the bytes are not a LearningSampleBatch.
        """
        fast, msg = _read(self.samples, data, 'LearningSampleBatch')
        if fast is not None:
            elements = fast[1]
        else:
            elements = [{'header.stamp': stamp_ns(m.header.stamp), 'next_stamp': stamp_ns(m.next_stamp),
                         'usable': m.usable, 'name': m.name, 'q': m.q, 'qd': m.qd,
                         'qdd_gramian': m.qdd_gramian, 'target': m.target} for m in msg.samples]
        readings, rejected = [], []
        for element in elements:
            try:
                readings.append(self._sample(element))
            except InvalidInput as error:
                rejected.append(error)
        return readings, rejected

    def _sample(self, values: Dict[str, object]) -> SampleReading:
        stamp, next_stamp = values['header.stamp'], values['next_stamp']
        if next_stamp <= stamp:
            raise InvalidInput('duration', f'next_stamp must be after the stamp, got {next_stamp} <= '
                               f'{stamp} ns')
        if not values.get('usable', True):   # the fast path decodes usable samples only
            return SampleReading(stamp, next_stamp, False, None, None)
        if 'name' in values:
            same_names('LearningSample.name', values['name'], self.names)
        x = np.concatenate([
            self._positions('LearningSample.q', values['q'], self.n),
            self._vector('LearningSample.qd', values['qd'], 'velocity'),
            self._vector('LearningSample.qdd_gramian', values['qdd_gramian'], 'acceleration')])
        return SampleReading(stamp, next_stamp, True, x,
                             self._vector('LearningSample.target', values['target'], 'effort'))

    def read_applied(self, data: bytes) -> List[Applied]:
        """The validated steps of an AppliedCommandBatch, in its order.

        :raises InvalidInput: if the bytes are not an AppliedCommandBatch (``encoding``), on other
            joints, an array of another length, values that are not finite or beyond their
            bounds, or a step that applied a command answering a later state than the step's
            (``out_of_bounds``: a command answers a state measured at or before its step).
        """
        fast, msg = _read(self.applied, data, 'AppliedCommandBatch')
        if fast is not None:
            elements = fast[1]
        else:
            elements = []
            for m in msg.steps:
                same_names('AppliedCommand.name', m.name, self.names)
                elements.append({'header.stamp': stamp_ns(m.header.stamp),
                                 'command_stamp': stamp_ns(m.command_stamp), 'hold': m.hold,
                                 'saturated': m.saturated,
                                 **{field: getattr(m, field) for field in APPLIED_ARRAYS}})
        return [self._applied(e) for e in elements]

    def _applied(self, e: Dict[str, object]) -> Applied:
        stamp, command_stamp = e['header.stamp'], None if e['hold'] else e['command_stamp']
        if command_stamp is not None and command_stamp > stamp:
            raise InvalidInput('out_of_bounds', f'AppliedCommand at t = {stamp * 1e-9:.3f} s '
                               f'applied a command answering t = {command_stamp * 1e-9:.3f} s, '
                               'a later state')
        return Applied(
            stamp, command_stamp, bool(e['saturated']),
            self._positions('AppliedCommand.position', e['position'], self.n),
            self._vector('AppliedCommand.velocity', e['velocity'], 'velocity'),
            self._positions('AppliedCommand.position_next', e['position_next'], self.n),
            self._vector('AppliedCommand.velocity_next', e['velocity_next'], 'velocity'),
            self._vector('AppliedCommand.qdd_desired', e['qdd_desired'], 'acceleration'),
            self._vector('AppliedCommand.compensation', e['compensation'], 'effort'),
            self._vector('AppliedCommand.effort', e['effort'], 'effort'))

    def encode_model(self, stamp: int, version: int, valid_from: int, valid_for: int,
                     samples_absorbed: int, model: gp.PosteriorMean,
                     sender: Optional[PointsSender] = None) -> bytes:
        """A MismatchModel of ``model`` (times in ns); with ``sender``, the terms whose points
        it sent before go without them (fl_learning.model_points)."""
        features = model.features
        points = [term.points for term in model.terms]
        points_versions = (sender.points_versions(version, points) if sender is not None
                           else [version] * len(points))
        return serialize_message(MismatchModel(
            header=Header(stamp=time_msg(stamp)), version=version, valid_from=time_msg(valid_from),
            valid_for=duration_msg(valid_for), name=self.names, samples_absorbed=samples_absorbed,
            input_scales=to_field(features.normalization.input_scales),
            output_scales=to_field(features.normalization.output_scales),
            velocity_feature_width=features.velocity_feature_width,
            terms=[KernelExpansion(dim=term.dim, signal_variance=to_field(term.signal_variance),
                                   length_scales=to_field(term.length_scales.ravel()),
                                   points=(to_field(term.points.ravel())
                                           if points_version == version else []),
                                   points_version=points_version,
                                   weights=to_field(term.weights.ravel()))
                   for term, points_version in zip(model.terms, points_versions)]))

    def read_model(self, data: bytes, receiver: Optional[PointsReceiver] = None) -> ModelReading:
        """A validated MismatchModel for this robot's joints; ``receiver`` resolves the terms
        sent without their points and keeps those of an accepted version (without one, every
        term must carry its points).

        :raises InvalidInput: on other joints, inconsistent shapes, values that are not finite
            (or not > 0 where they must be), more than :data:`MAX_MODEL_POINTS` points, points
            not received ('unresolved'), or bytes that are not a MismatchModel.
        """
        try:
            msg = deserialize_message(data, MismatchModel)
        except Exception as error:   # rclpy raises several types for bytes of another type
            raise InvalidInput('encoding', f'not a MismatchModel: {error}') from error
        same_names('MismatchModel.name', msg.name, self.names)
        valid_for = stamp_ns(msg.valid_for)
        if valid_for <= 0:
            raise InvalidInput('duration', f'valid_for must be > 0, got {valid_for} ns')
        n = self.n
        points = sum(max(len(term.weights) // n, len(term.points) // max(term.dim, 1))
                     for term in msg.terms)
        if points > MAX_MODEL_POINTS:
            raise InvalidInput('size', f'MismatchModel has {points} points, at most '
                               f'{MAX_MODEL_POINTS} are accepted')
        receiver = receiver or PointsReceiver()
        term_points, points_versions = [], []
        try:
            features = gp.InputFeatures(gp.Normalization(_array(msg.input_scales),
                                                         _array(msg.output_scales)),
                                        msg.velocity_feature_width)
            if features.n_joints != n:
                raise ValueError(f'{features.n_joints} output scales for {n} joints')
            terms = []
            for index, term in enumerate(msg.terms):
                dim = term.dim
                if dim < 1 or len(term.points) % dim:
                    raise ValueError(f'{len(term.points)} point coordinates in dimension {dim}')
                if term.points_version != msg.version and len(term.points):
                    raise ValueError(f'term {index} has points and refers to those of version '
                                     f'{term.points_version}')
                try:
                    resolved = receiver.resolve(msg.version, index, term.points_version,
                                                _array(term.points).reshape(-1, dim))
                except ValueError as error:
                    raise InvalidInput('unresolved', f'MismatchModel {msg.version}: {error}') \
                        from error
                count = len(resolved)
                terms.append(gp.KernelExpansion(
                    _array(term.length_scales).reshape(-1, dim) if len(term.length_scales) % dim == 0
                    else _array(term.length_scales), _array(term.signal_variance), resolved,
                    _array(term.weights).reshape(n, count) if len(term.weights) == n * count
                    else _array(term.weights)))
                term_points.append(terms[-1].points)
                points_versions.append(term.points_version)
            model = gp.PosteriorMean(features, tuple(terms))
        except InvalidInput:
            raise
        except ValueError as error:
            raise InvalidInput('model', f'MismatchModel: {error}') from error
        receiver.keep(msg.version, term_points, points_versions)
        return ModelReading(stamp_ns(msg.header.stamp), msg.version, stamp_ns(msg.valid_from),
                            valid_for, msg.samples_absorbed, model)

    def read_plan(self, data: bytes) -> PlanReading:
        """An acceleration command followed by any number of rows (the fast path: as many as the
        last one read had)."""
        values, msg = self.plan.read(data)
        if msg is not None:
            same_names('AccelerationCommand.name', msg.name, self.names)
            values = {'header.stamp': stamp_ns(msg.header.stamp),
                      'valid_from': stamp_ns(msg.valid_from), 'valid_for': stamp_ns(msg.valid_for),
                      'qdd_desired': msg.qdd_desired, 'qdd_following': msg.qdd_following}
        if values['valid_for'] <= 0:
            raise InvalidInput('duration', f'valid_for must be > 0, got {values["valid_for"]} ns')
        following = values.get('qdd_following', ())
        rows, extra = divmod(len(following), self.n)
        if extra:
            raise InvalidInput('length', f'AccelerationCommand.qdd_following has {len(following)} '
                               f'values, not rows of {self.n} joints')
        plan = PlanReading(values['header.stamp'], values['valid_from'], values['valid_for'],
                           self._vector('AccelerationCommand.qdd_desired', values['qdd_desired'],
                                        'acceleration'),
                           self._vector('AccelerationCommand.qdd_following', following,
                                        'acceleration', rows).reshape(rows, self.n))
        if msg is not None and rows <= MAX_PLAN_ROWS:   # the next one is read on the fast path
            self.plan = self._plan_layout(rows)
        return plan

    def _plan_layout(self, rows: int) -> FixedLayout:
        return FixedLayout(AccelerationCommand(name=self.names, qdd_desired=[0.0] * self.n,
                                               qdd_following=[0.0] * (rows * self.n)),
                           ['header.stamp', 'valid_from', 'valid_for', 'qdd_desired',
                            'solve_time_us', 'status', 'iterations']
                           + ['qdd_following'] * (rows > 0))   # an empty one is fixed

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
            self._positions('ReferencePreview.positions', values['positions'], size).reshape(shape),
            self._vector('ReferencePreview.velocities', values['velocities'], 'velocity',
                         points).reshape(shape))

    def _vector(self, field: str, values, kind: str, points: int = 1) -> np.ndarray:
        """``values`` of ``points`` joint vectors, finite and within the ``kind`` bound."""
        bound = None if self.bounds is None else getattr(self.bounds, kind)
        if bound is not None and points != 1:
            bound = np.tile(bound, points)
        return finite_vector(field, values, points * self.n, bound)

    def _positions(self, field: str, values, size: int) -> np.ndarray:
        """``size`` positions (whole joint vectors), finite and within the position bounds."""
        array = finite_vector(field, values, size)
        if self.bounds is None:
            return array
        points = array.reshape(-1, self.n)
        within(field, points, self.bounds.position_lower, self.bounds.position_upper)
        return array


def _array(values) -> np.ndarray:
    """A float64[] field as a float array, without a copy (read-only)."""
    return np.frombuffer(values, dtype=float) if len(values) else np.zeros(0)
