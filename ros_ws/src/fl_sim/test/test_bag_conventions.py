"""Conventions a bag carries: header stamps read from CDR bytes, QoS profiles as rosbag2's YAML,
and the recorder's and replay's QoS choices from recorded offers."""

import struct

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fl_learning.cdr import leading_stamp_ns
from fl_sim.bag import (DURATION_INFINITE_NS, OfferedQos,
                        qos_profiles_from_yaml, qos_profiles_to_yaml)
from fl_sim.recorder_node import subscription_qos
from fl_sim.replay import publisher_qos


def test_stamp_read_from_little_endian_cdr():
    message = JointState()
    message.header.stamp.sec, message.header.stamp.nanosec = 1_234_567, 890_123_456
    message.name = ['a', 'b']
    assert leading_stamp_ns(serialize_message(message)) == 1_234_567_890_123_456
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 7, 5
    assert leading_stamp_ns(serialize_message(clock)) == 7_000_000_005


def test_stamp_read_from_big_endian_cdr():
    data = b'\x00\x00\x00\x00' + struct.pack('>iI', 3, 999_999_999) + b'\x00' * 8
    assert leading_stamp_ns(data) == 3_999_999_999


@pytest.mark.parametrize('data', [
    b'\x00\x01\x00\x00' + struct.pack('<iI', 1, 2)[:7],        # too short
    b'\x00\x11\x00\x00' + struct.pack('<iI', 1, 2),             # unknown encapsulation
    b'\x00\x01\x00\x00' + struct.pack('<iI', -1, 2),            # before the epoch
    b'\x00\x01\x00\x00' + struct.pack('<iI', 1, 1_000_000_000),  # nanosec not normalised
])
def test_unusable_stamps_give_none(data):
    assert leading_stamp_ns(data) is None


# rosbag2 (Jazzy, metadata version 9) writes a publisher profile as this YAML.
ROSBAG2_PROFILE_YAML = """\
- history: unknown
  depth: 0
  reliability: reliable
  durability: transient_local
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def test_qos_yaml_is_rosbag2s():
    profile = OfferedQos(history='unknown', depth=0, durability='transient_local')
    assert qos_profiles_to_yaml([profile]) == ROSBAG2_PROFILE_YAML
    assert qos_profiles_from_yaml(ROSBAG2_PROFILE_YAML) == [profile]


def test_qos_yaml_round_trip_and_older_integer_policies():
    profiles = [OfferedQos(), OfferedQos(history='keep_all', depth=5, reliability='best_effort',
                                         deadline_ns=1_500_000_000, lifespan_ns=3,
                                         liveliness='manual_by_topic',
                                         avoid_ros_namespace_conventions=True)]
    assert qos_profiles_from_yaml(qos_profiles_to_yaml(profiles)) == profiles
    assert qos_profiles_from_yaml('') == []
    older = ROSBAG2_PROFILE_YAML.replace('reliability: reliable', 'reliability: 2') \
        .replace('durability: transient_local', 'durability: 1').replace('history: unknown',
                                                                          'history: 1')
    assert qos_profiles_from_yaml(older) == [OfferedQos(history='keep_last', depth=0,
                                                        reliability='best_effort',
                                                        durability='transient_local')]


def test_invalid_policy_is_refused():
    with pytest.raises(ValueError, match='reliability'):
        OfferedQos(reliability='sometimes')


def test_recorder_subscribes_to_connect_to_every_offer():
    latched = OfferedQos(durability='transient_local')
    qos, warnings = subscription_qos([latched, latched], depth=123)
    assert (qos.history, qos.depth) == (HistoryPolicy.KEEP_LAST, 123)
    assert qos.reliability == ReliabilityPolicy.RELIABLE
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert warnings == []
    qos, warnings = subscription_qos([latched, OfferedQos(reliability='best_effort')], depth=1)
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.durability == DurabilityPolicy.VOLATILE
    assert len(warnings) == 2


def test_replay_offers_the_recorded_profile_when_publishers_agree():
    recorded = OfferedQos(history='unknown', depth=0, reliability='best_effort',
                          durability='transient_local', deadline_ns=2_000_000_000)
    qos = publisher_qos([recorded, recorded], depth=50)
    assert (qos.history, qos.depth) == (HistoryPolicy.KEEP_LAST, 50)
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.deadline.nanoseconds == 2_000_000_000
    assert qos.lifespan.nanoseconds == DURATION_INFINITE_NS
    mixed = publisher_qos([recorded, OfferedQos()], depth=50)
    assert mixed.reliability == ReliabilityPolicy.RELIABLE
    assert mixed.durability == DurabilityPolicy.VOLATILE
