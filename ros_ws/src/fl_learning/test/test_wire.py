"""Fixed-layout CDR codecs and the validated readers the nodes use (fl_learning.fixed_layout, .wire)."""

import dataclasses
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from fl_msgs.msg import AccelerationCommand, MismatchModel
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from fl_learning import gp
from fl_learning.cdr import ENCAPSULATION_SIZE, layout
from fl_learning.fixed_layout import FixedLayout
from fl_learning.transitions import Applied
from fl_learning.validation import InvalidInput
from fl_learning.model_points import PointsReceiver, PointsSender
from fl_learning.wire import MAX_MODEL_POINTS, SAMPLE_FIELDS, Wire

JOINTS = [f'joint_{i}' for i in range(1, 8)]
FIELDS = ['header.stamp', 'position', 'velocity', 'effort']


def state(names=JOINTS, position=None, stamp_ns=1_234_567_890) -> JointState:
    msg = JointState(name=list(names), position=list(position or np.linspace(-1, 1, len(names))),
                     velocity=[0.5] * len(names), effort=[2.0] * len(names))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def template() -> JointState:
    zeros = [0.0] * len(JOINTS)
    return JointState(name=JOINTS, position=zeros, velocity=zeros, effort=zeros)


def test_encoded_bytes_deserialize_to_the_values_written():
    codec = FixedLayout(template(), FIELDS)
    q = np.linspace(-1.0, 1.0, 7)
    msg = deserialize_message(codec.encode(header__stamp=1_234_567_890, position=q,
                                           velocity=np.full(7, 0.5), effort=np.full(7, 2.0)),
                              JointState)
    assert list(msg.name) == JOINTS and list(msg.position) == q.tolist()
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 234_567_890)


def test_padding_is_zero_so_two_codecs_write_the_same_bytes():
    """rmw leaves padding unspecified; bags compare bit for bit only if encode zeroes it."""
    values = dict(header__stamp=5, position=np.ones(7), velocity=np.ones(7), effort=np.ones(7))
    first, second = (FixedLayout(template(), FIELDS).encode(**values) for _ in range(2))
    assert first == second
    spans, size = layout(template())
    covered = {i for span in spans for i in range(span.offset, span.offset + span.size)}
    padding = [first[i] for i in range(ENCAPSULATION_SIZE, size) if i not in covered]
    assert padding and not any(padding)


def test_read_gives_the_values_of_any_publisher_s_message_fast_path_or_not():
    """rclpy's serializer may leave other bytes in the padding: then the slow path reads it."""
    codec = FixedLayout(template(), FIELDS)
    values, msg = codec.read(serialize_message(state()))
    stamp = values['header.stamp'] if msg is None else \
        msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    position = values['position'] if msg is None else msg.position
    assert stamp == 1_234_567_890
    np.testing.assert_array_equal(position, np.linspace(-1, 1, 7))


def test_decode_reads_what_encode_wrote():
    codec = FixedLayout(template(), FIELDS)
    q = np.linspace(-1, 1, 7)
    values = codec.decode(codec.encode(header__stamp=42, position=q, velocity=q, effort=q))
    assert values['header.stamp'] == 42
    np.testing.assert_array_equal(values['effort'], q)


@pytest.mark.parametrize('other', [state(names=JOINTS[::-1]), state(names=JOINTS[:6])])
def test_other_shapes_fall_back_to_rclpy(other):
    codec = FixedLayout(template(), FIELDS)
    data = serialize_message(other)
    assert codec.decode(data) is None
    values, msg = codec.read(data)
    assert values is None and list(msg.name) == list(other.name)


def test_unpatchable_or_unknown_fields_are_refused():
    for path in ('name', 'no_such_field'):
        with pytest.raises(ValueError, match='not a patchable field'):
            FixedLayout(template(), [path])
    with pytest.raises(ValueError, match='needs 7 values'):
        FixedLayout(template(), FIELDS).encode(position=np.ones(6))


@pytest.mark.parametrize('msg,kind', [
    (state(position=[math.nan] + [0.0] * 6), 'non_finite'),
    (state(names=JOINTS[:6]), 'names'),
    (state(names=JOINTS[1::-1] + JOINTS[2:]), 'names'),
])
def test_read_state_rejects_bad_messages_with_their_kind(msg, kind):
    with pytest.raises(InvalidInput) as error:
        Wire(JOINTS).read_state(serialize_message(msg))
    assert error.value.kind == kind


def test_read_state_rejects_wrong_lengths_with_the_right_names():
    msg = state()
    msg.velocity = [0.5] * 6
    with pytest.raises(InvalidInput) as error:
        Wire(JOINTS).read_state(serialize_message(msg))
    assert error.value.kind == 'length'


def test_read_state_of_an_encoded_state_round_trips():
    wire = Wire(JOINTS)
    q, qd = np.linspace(0, 1, 7), np.linspace(1, 2, 7)
    reading = wire.read_state(wire.encode_state(7_000_000, q, qd, np.zeros(7)))
    assert reading.stamp == 7_000_000
    np.testing.assert_array_equal(reading.q, q)
    np.testing.assert_array_equal(reading.qd, qd)


def sample_fields(stamp: int, next_stamp: int, usable: bool = True, value: float = 0.5) -> dict:
    """One sample of a batch as Wire.encode_samples takes it."""
    fields = {'header.stamp': stamp, 'next_stamp': next_stamp}
    if not usable:
        return {**fields, 'unusable_reason': 'hold command'}
    values = np.linspace(-1, 1, 7) * value
    return {**fields, **{name: values for name in SAMPLE_FIELDS[2:]}}


@pytest.mark.parametrize('usable', [True, False])
def test_read_samples_gives_their_windows_and_refuses_one_that_ends_before_it_starts(usable):
    """All usable: the fast path; one unusable: the batch is built and read by rclpy."""
    wire = Wire(JOINTS)
    good = [sample_fields(k * 1_000_000, (k + 4) * 1_000_000, usable or k != 1) for k in range(3)]
    readings, rejected = wire.read_samples(wire.encode_samples(6_000_000, good))
    assert rejected == []
    assert [(r.stamp, r.next_stamp, r.usable) for r in readings] == [
        (k * 1_000_000, (k + 4) * 1_000_000, usable or k != 1) for k in range(3)]
    assert [r.x is None for r in readings] == [not (usable or k != 1) for k in range(3)]
    np.testing.assert_array_equal(readings[0].y, np.linspace(-1, 1, 7) * 0.5)
    for next_stamp in (3_000_000, 2_000_000):   # the one bad sample goes, the others stay
        bad = good[:2] + [sample_fields(3_000_000, next_stamp, usable)]
        readings, rejected = wire.read_samples(wire.encode_samples(3_000_000, bad))
        assert len(readings) == 2 and [error.kind for error in rejected] == ['duration']


def test_a_batch_of_any_length_is_read_and_a_bad_sample_in_it_is_refused_alone():
    wire = Wire(JOINTS)
    for count in (1, 10, 17):
        batch = [sample_fields(k * 1_000_000, (k + 1) * 1_000_000) for k in range(count)]
        readings, rejected = wire.read_samples(wire.encode_samples(count * 1_000_000, batch))
        assert len(readings) == count and not rejected
    batch = [sample_fields(k * 1_000_000, (k + 1) * 1_000_000) for k in range(3)]
    batch[1] = sample_fields(1_000_000, 2_000_000, value=np.nan)
    readings, rejected = wire.read_samples(wire.encode_samples(3_000_000, batch))
    assert [r.stamp for r in readings] == [0, 2_000_000]
    assert [error.kind for error in rejected] == ['non_finite']
    other = Wire([*JOINTS[:-1], 'another_joint'])
    readings, rejected = wire.read_samples(other.encode_samples(3_000_000, batch[:1]))
    assert readings == [] and [error.kind for error in rejected] == ['names']
    with pytest.raises(InvalidInput) as error:
        wire.read_samples(b'\x00\x01\x00\x00 not a batch')
    assert error.value.kind == 'encoding'


def applied(stamp: int, command_stamp, saturated: bool = False, seed: int = 0) -> Applied:
    rng = np.random.default_rng(seed)
    return Applied(stamp, command_stamp, saturated, *rng.uniform(-0.5, 0.5, (7, 7)))


def same_steps(got, expected) -> bool:
    return len(got) == len(expected) and all(
        all(np.array_equal(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
        for a, b in zip(got, expected))


def test_applied_steps_round_trip():
    wire = Wire(JOINTS)
    steps = [applied(0, 0), applied(1_000_000, None, seed=1),
             applied(2_000_000, 1_000_000, True, 2)]
    got = wire.read_applied(wire.encode_applied(2_000_000, steps))
    assert same_steps(got, steps)
    assert [s.fresh for s in got] == [True, False, False]
    assert [s.stale for s in got] == [False, False, True]


def model(points: int = 5, terms: int = 2) -> gp.PosteriorMean:
    rng = np.random.default_rng(0)
    features = gp.InputFeatures(gp.Normalization(rng.uniform(1, 2, 21), rng.uniform(1, 2, 7)), 0.1)
    return gp.PosteriorMean(features, tuple(gp.KernelExpansion(
        rng.uniform(0.5, 2, (7, 28)), rng.uniform(0.5, 2, 7), rng.normal(size=(points, 28)),
        rng.normal(size=(7, points))) for _ in range(terms)))


def test_a_model_version_round_trips_and_predicts_the_same_to_the_bit():
    wire, sent = Wire(JOINTS), model()
    reading = wire.read_model(wire.encode_model(50_000_000, 3, 60_000_000, 50_000_000, 123, sent))
    assert (reading.stamp, reading.version, reading.valid_from, reading.valid_for,
            reading.samples_absorbed, reading.model.points) == (
        50_000_000, 3, 60_000_000, 50_000_000, 123, 10)
    x = np.linspace(-1, 1, 21)
    np.testing.assert_array_equal(reading.model.predict(x[:7], x[7:14], x[14:]),
                                  sent.predict(x[:7], x[7:14], x[14:]))
    empty = wire.read_model(wire.encode_model(0, 0, 0, 60_000_000, 0, model(terms=0)))
    np.testing.assert_array_equal(empty.model.predict(x[:7], x[7:14], x[14:]), np.zeros(7))


@pytest.mark.parametrize('damage, kind', [
    (lambda m: setattr(m, 'name', [*JOINTS[:-1], 'another_joint']), 'names'),
    (lambda m: setattr(m.terms[0], 'weights', [np.nan] * len(m.terms[0].weights)), 'model'),
    (lambda m: setattr(m.terms[0], 'weights', m.terms[0].weights[:-1]), 'model'),
    (lambda m: setattr(m.terms[0], 'points', m.terms[0].points[:-1]), 'model'),
    (lambda m: setattr(m, 'output_scales', [0.0] * 7), 'model'),
    (lambda m: setattr(m, 'input_scales', [1.0] * 14), 'model'),
    (lambda m: setattr(m.terms[0], 'dim', 21), 'model'),
    (lambda m: setattr(m.terms[0], 'dim', 0), 'model'),
    (lambda m: setattr(m, 'valid_for', Duration()), 'duration'),
    (lambda m: setattr(m.terms[0], 'points', [0.0] * 28 * (MAX_MODEL_POINTS + 1)), 'size'),
])
def test_a_bad_model_version_is_refused_with_its_kind(damage, kind):
    wire = Wire(JOINTS)
    msg = deserialize_message(wire.encode_model(0, 1, 0, 50_000_000, 5, model()), MismatchModel)
    damage(msg)
    with pytest.raises(InvalidInput) as error:
        wire.read_model(serialize_message(msg))
    assert error.value.kind == kind


def bounded_wire(points: int = 1) -> Wire:
    from fl_learning.input_bounds import InputBounds
    from fl_learning.robot_model import JointLimits
    ones = np.ones(7)
    return Wire(JOINTS, points, InputBounds.from_limits(JointLimits(-2 * ones, 3 * ones, ones,
                                                                    np.full(7, 50.0))))


@pytest.mark.parametrize('change, field', [
    ({'position': 3.2}, 'JointState.position[2]'), ({'position': -2.2}, 'JointState.position[2]'),
    ({'velocity': 1e200}, 'JointState.velocity[2]'), ({'velocity': -10.5}, 'JointState.velocity[2]')])
def test_a_finite_but_absurd_state_is_out_of_bounds_and_a_bounded_one_is_read(change, field):
    """Limits [-2, 3] rad, 1 rad/s: positions within 0.1 rad of them, velocities within 10x."""
    wire = bounded_wire()
    q, qd = np.zeros(7), np.zeros(7)
    q[:2], qd[:2] = (3.09, -2.09), (9.9, -9.9)
    np.testing.assert_array_equal(wire.read_state(wire.encode_state(0, q, qd, np.zeros(7))).q, q)
    for name, value in change.items():
        {'position': q, 'velocity': qd}[name][2] = value
    with pytest.raises(InvalidInput) as error:
        wire.read_state(wire.encode_state(0, q, qd, np.zeros(7)))
    assert error.value.kind == 'out_of_bounds' and error.value.detail.startswith(field)


def test_absurd_torques_accelerations_samples_and_previews_are_out_of_bounds():
    wire, zero = bounded_wire(points=2), np.zeros(7)
    torque = dict(header__stamp=0, effort=np.full(7, 499.0), effort_nominal=zero,
                  compensation=zero, qdd_desired=np.full(7, 1.9e5))
    assert wire.read_torque(wire.encode_torque(**torque)).stamp == 0   # 10 x 50 N m, 2e5 rad/s²
    for name, value in (('effort', 501.0), ('compensation', -1e200), ('qdd_desired', 2.1e5)):
        with pytest.raises(InvalidInput, match=f'TorqueCommand.{name}') as error:
            wire.read_torque(wire.encode_torque(**{**torque, name: np.full(7, value)}))
        assert error.value.kind == 'out_of_bounds'
    plan = dict(header__stamp=0, valid_from=0, valid_for=5_000_000, qdd_desired=np.full(7, 1e200))
    with pytest.raises(InvalidInput, match='AccelerationCommand.qdd_desired'):
        wire.read_plan(wire.encode_plan(**plan))
    sample = {**sample_fields(0, 1_000_000), 'target': np.full(7, 1e200)}
    readings, rejected = wire.read_samples(wire.encode_samples(0, [sample_fields(0, 1_000_000), sample]))
    assert len(readings) == 1 and [e.kind for e in rejected] == ['out_of_bounds']
    far = np.tile(np.linspace(-1, 1, 7), (2, 1))
    far[1, 6] = 3.5
    with pytest.raises(InvalidInput, match=r'ReferencePreview.positions\[13\]'):
        wire.read_preview(wire.encode_preview(0, 5_000_000, far, np.zeros((2, 7))))


def test_a_plan_carries_its_following_rows_and_a_reader_adopts_their_count():
    """The MPC's wire sends horizon − 1 following rows on its fast path; the controller's wire
    (no count given) reads the first such command through rclpy, then on its fast path."""
    names = [f'j{i}' for i in range(7)]
    rows = np.arange(3 * 7, dtype=float).reshape(3, 7)
    data = Wire(names, plan_rows=3).encode_plan(header__stamp=5, valid_from=10, valid_for=5,
                                                qdd_desired=np.ones(7), qdd_following=rows.ravel())
    reader = Wire(names)
    assert reader.plan.decode(data) is None
    for _ in range(2):
        plan = reader.read_plan(data)
        np.testing.assert_array_equal(plan.following, rows)
        np.testing.assert_array_equal(plan.qdd, np.ones(7))
        assert (plan.stamp, plan.valid_from, plan.valid_for) == (5, 10, 5)
    assert reader.plan.decode(data) is not None
    odd = deserialize_message(data, AccelerationCommand)
    odd.qdd_following = odd.qdd_following[:-1]
    with pytest.raises(InvalidInput, match='not rows of 7 joints') as error:
        reader.read_plan(serialize_message(odd))
    assert error.value.kind == 'length'
    bounded = bounded_wire()
    absurd = Wire(JOINTS, plan_rows=2).encode_plan(
        header__stamp=0, valid_from=0, valid_for=5, qdd_desired=np.zeros(7),
        qdd_following=np.r_[np.zeros(7), np.full(7, 1e200)])
    with pytest.raises(InvalidInput, match=r'AccelerationCommand.qdd_following\[7\]') as error:
        bounded.read_plan(absurd)
    assert error.value.kind == 'out_of_bounds'


def test_an_applied_command_answering_a_later_state_is_out_of_bounds():
    wire = Wire(JOINTS)
    with pytest.raises(InvalidInput, match='a later state') as error:
        wire.read_applied(wire.encode_applied(1_000_000, [applied(1_000_000, 2_000_000)]))
    assert error.value.kind == 'out_of_bounds'
    held = [applied(1_000_000, None)]   # a held step has no command: nothing to compare
    assert same_steps(wire.read_applied(wire.encode_applied(1_000_000, held)), held)


@pytest.mark.parametrize('field', ['q', 'qd_next', 'qdd_desired', 'effort'])
def test_an_applied_step_with_an_absurd_value_is_out_of_bounds(field):
    wire, step = bounded_wire(), applied(0, 0)
    value = getattr(step, field).copy()
    value[3] = 1e200
    absurd = dataclasses.replace(step, **{field: value})
    with pytest.raises(InvalidInput) as error:
        wire.read_applied(wire.encode_applied(0, [absurd]))
    assert error.value.kind == 'out_of_bounds'


def test_a_version_with_the_points_sent_before_goes_without_them_and_predicts_the_same():
    sender, receiver, wire = PointsSender(keyframe_versions=3), PointsReceiver(), Wire(JOINTS)
    x = np.linspace(-1, 1, 21)
    sent = model()
    sizes = []
    for version in range(5):
        data = wire.encode_model(0, version, 0, 10_000_000, 0, sent, sender)
        sizes.append(len(data))
        reading = wire.read_model(data, receiver)
        np.testing.assert_array_equal(reading.model.predict(x[:7], x[7:14], x[14:]),
                                      sent.predict(x[:7], x[7:14], x[14:]))
    # in full at versions 0 and 3 (the keyframe), by reference in between
    assert sizes[1] == sizes[2] == sizes[4] < sizes[0] == sizes[3]
    moved = model(points=6)   # other points: sent in full at once
    assert len(wire.encode_model(0, 5, 0, 10_000_000, 0, moved, sender)) > sizes[0]


def test_a_reference_to_points_not_received_is_refused_and_the_next_full_version_resolves():
    sender, wire = PointsSender(keyframe_versions=3), Wire(JOINTS)
    versions = [wire.encode_model(0, v, 0, 10_000_000, 0, model(), sender) for v in range(4)]
    receiver = PointsReceiver()   # joined late: version 0 (the points) was not received
    for lost in versions[1:3]:
        with pytest.raises(InvalidInput) as error:
            wire.read_model(lost, receiver)
        assert error.value.kind == 'unresolved'
    assert wire.read_model(versions[3], receiver).model.points == 10
    with pytest.raises(InvalidInput) as error:   # and no receiver: the points must be there
        wire.read_model(versions[1])
    assert error.value.kind == 'unresolved'
