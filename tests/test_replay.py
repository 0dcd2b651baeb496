"""``fl_bag replay`` over DDS: the recorded bytes of every topic, in order, with the recorded QoS,
and a /clock that is the recorded one or follows the header stamps; topic filter; bad requests."""

import subprocess
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import deserialize_message, serialize_message

from fl_sim.bag import BagWriter, OfferedQos, message_class
from support import spin_until
from support.graph_traffic import TrafficMessages, stamp_ns

pytestmark = pytest.mark.ros

FL_BAG = Path(__file__).resolve().parents[1] / 'scripts' / 'fl_bag'
T0 = 1_700_000_000_000_000_000  # [ns]
TYPES = {'/joint_states': 'sensor_msgs/msg/JointState',
         '/fl/samples': 'fl_msgs/msg/LearningSample',
         '/clock': 'rosgraph_msgs/msg/Clock',
         '/robot_description': 'std_msgs/msg/String'}
LATCHED = OfferedQos(history='unknown', depth=0, durability='transient_local')


def write_bag(path: Path, count: int, with_clock: bool) -> dict:
    """1 kHz of /joint_states, /fl/samples (and /clock), /robot_description once; the payloads
    per topic in recorded order."""
    topics = {topic: type_name for topic, type_name in TYPES.items()
              if with_clock or topic != '/clock'}
    messages = TrafficMessages(topics)
    payloads = {topic: [] for topic in topics}
    with BagWriter(path, chunk_size=8192) as bag:
        channels = {topic: bag.add_topic(topic, type_name,
                                         [LATCHED if topic == '/robot_description'
                                          else OfferedQos(history='unknown', depth=0)])
                    for topic, type_name in topics.items()}
        data = serialize_message(messages.templates['/robot_description'])
        bag.write(channels['/robot_description'], T0, data)
        payloads['/robot_description'].append(data)
        for k in range(count):
            for offset, topic in enumerate(t for t in topics if t != '/robot_description'):
                data = serialize_message(messages.at(topic, k, 1000.0))
                bag.write(channels[topic], T0 + k * 1_000_000 + offset * 1000, data)
                payloads[topic].append(data)
    return payloads


def on_the_wire(payloads):
    """CDR payloads as a subscriber receives them: padded with zeros to a multiple of 4 bytes."""
    return [data + bytes(-len(data) % 4) for data in payloads]


def subscribe_raw(node, topics) -> dict:
    received = {topic: [] for topic in topics}
    for topic in topics:
        qos = QoSProfile(depth=10000, durability=DurabilityPolicy.TRANSIENT_LOCAL
                         if topic == '/robot_description' else DurabilityPolicy.VOLATILE)
        node.create_subscription(message_class(TYPES[topic]), topic, received[topic].append,
                                 qos, raw=True)
    return received


def replay(node, received, expected_total, *arguments):
    """Run fl_bag replay while spinning ``node`` until it got ``expected_total`` messages."""
    process = subprocess.Popen([str(FL_BAG), 'replay', *arguments, '--wait-for-subscribers',
                                '30'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True)
    try:
        spin_until(node, lambda: sum(map(len, received.values())) >= expected_total
                   and process.poll() is not None, timeout=90.0)
        # anything unexpected (filtered topics, clock) would have arrived by now too
        spin_until(node, lambda: False, timeout=0.5)
    finally:
        if process.poll() is None:
            process.terminate()
        output = process.communicate(timeout=30.0)[0]
    assert process.returncode == 0, output
    return output


@pytest.mark.parametrize('clock', ['--clock', '--no-clock'])
def test_replays_recorded_payloads_and_clock(ros_node, tmp_path, clock):
    bag = tmp_path / 'run.mcap'
    payloads = write_bag(bag, count=1500, with_clock=True)
    received = subscribe_raw(ros_node, TYPES)
    expected = {topic: data for topic, data in payloads.items()
                if clock == '--clock' or topic != '/clock'}
    output = replay(ros_node, received, sum(map(len, expected.values())), str(bag),
                    '--rate', '2', clock)
    for topic in TYPES:
        assert received[topic] == on_the_wire(expected.get(topic, [])), topic
    assert 'published' in output


def test_clock_follows_header_stamps_and_topics_are_filtered(ros_node, tmp_path):
    bag = tmp_path / 'run.mcap'
    payloads = write_bag(bag, count=1000, with_clock=False)
    received = subscribe_raw(ros_node, TYPES)
    replay(ros_node, received, 2000, str(bag), '--rate', '4', '--topics', '/joint_states')
    assert received['/joint_states'] == on_the_wire(payloads['/joint_states'])
    assert received['/fl/samples'] == [] and received['/robot_description'] == []
    clock_type = message_class('rosgraph_msgs/msg/Clock')
    clocks = [deserialize_message(data, clock_type).clock for data in received['/clock']]
    assert [c.sec * 1_000_000_000 + c.nanosec for c in clocks] == [
        stamp_ns(k, 1000.0) for k in range(1000)]


def test_unknown_topic_is_refused(tmp_path):
    bag = tmp_path / 'run.mcap'
    write_bag(bag, count=3, with_clock=False)
    done = subprocess.run([str(FL_BAG), 'replay', str(bag), '--topics', '/nope'],
                          capture_output=True, text=True, timeout=60.0)
    assert done.returncode == 2
    assert 'no topic /nope' in done.stderr and '/joint_states' in done.stderr
