"""Fixed-layout CDR codecs and the validated readers the nodes use (fl_learning.fixed_layout, .wire)."""

import math

import numpy as np
import pytest
from fl_msgs.msg import LearningSample
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from fl_learning.cdr import ENCAPSULATION_SIZE, layout
from fl_learning.fixed_layout import FixedLayout
from fl_learning.validation import InvalidInput
from fl_learning.wire import Wire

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


def sample_bytes(wire: Wire, stamp: int, next_stamp: int, usable: bool = True) -> bytes:
    if usable:
        values = np.linspace(-1, 1, 7)
        return wire.encode_sample(header__stamp=stamp, next_stamp=next_stamp, q=values, qd=values,
                                  qdd_desired=values, qdd_gramian=values, compensation=values,
                                  target=values)
    msg = LearningSample(name=JOINTS, usable=False, unusable_reason='hold command')
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.next_stamp.sec, msg.next_stamp.nanosec = divmod(next_stamp, 1_000_000_000)
    return serialize_message(msg)


@pytest.mark.parametrize('usable', [True, False])
def test_read_sample_gives_its_window_and_refuses_one_that_ends_before_it_starts(usable):
    wire = Wire(JOINTS)
    reading = wire.read_sample(sample_bytes(wire, 3_000_000, 7_000_000, usable))
    assert (reading.stamp, reading.next_stamp, reading.usable) == (3_000_000, 7_000_000, usable)
    assert (reading.x is None) == (not usable)
    for next_stamp in (3_000_000, 2_000_000):
        with pytest.raises(InvalidInput) as error:
            wire.read_sample(sample_bytes(wire, 3_000_000, next_stamp, usable))
        assert error.value.kind == 'duration'
