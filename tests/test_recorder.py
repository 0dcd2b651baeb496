"""The recorder against real publishers over DDS: every message, rosbag2's layout, drops counted,
SIGINT/SIGTERM finish the file, SIGKILL leaves every closed chunk readable, bad parameters refused.
"""

import array
import io
import signal
import struct
import subprocess
import time

import numpy as np
import pytest
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from fl_sim.bag import (MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING_MSG, iter_messages,
                        message_definition, read_info, read_topics)
from fl_sim.processes import ros_arguments
from fl_sim.recorder_node import RecorderNode
from support import python_script
from support.graph_traffic import LATCHED_TOPICS, RATE_TOPICS, TrafficMessages, stamp_ns

pytestmark = pytest.mark.ros

GRAPH_TYPES = {**RATE_TOPICS, **LATCHED_TOPICS}


def start_recorder(processes, output, **parameters):
    recorder = processes('fl_sim', 'recorder', ros_arguments({'output': str(output),
                                                               **parameters}))
    assert recorder.wait_for_log('writing', timeout=30.0), recorder.log()
    return recorder


def publish(count, *options, timeout=120.0):
    """Run the traffic publisher to the end (it waits for the recorder's subscriptions)."""
    done = subprocess.run(python_script('publish_graph_traffic.py') + [str(count), *options],
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stdout + done.stderr
    return done


def sequence_like(value):
    return isinstance(value, (list, tuple, array.array, bytes, np.ndarray))


def assert_same_values(ours, theirs, path):
    """Field by field, recursively: a generated ROS message vs an mcap_ros2 decoded one."""
    for name in ours.get_fields_and_field_types():
        mine, other = getattr(ours, name), getattr(theirs, name)
        if hasattr(mine, 'get_fields_and_field_types'):
            assert_same_values(mine, other, f'{path}.{name}')
        elif sequence_like(mine) and len(mine) and hasattr(mine[0], 'get_fields_and_field_types'):
            assert len(mine) == len(other), f'{path}.{name}'
            for index, (a, b) in enumerate(zip(mine, other)):
                assert_same_values(a, b, f'{path}.{name}[{index}]')
        elif sequence_like(mine):
            assert list(mine) == list(other), f'{path}.{name}'
        else:
            assert mine == other, f'{path}.{name}'


def test_records_every_message_of_the_graph_at_1khz(processes, tmp_path):
    count = 3000
    output = tmp_path / 'graph.mcap'
    recorder = start_recorder(processes, output)
    before = time.time_ns()
    publish(count)
    after = time.time_ns()
    assert recorder.stop(timeout=30.0, sig=signal.SIGINT) == 0, recorder.log()   # after a burst, on a loaded machine

    info = read_info(output)
    assert info.finished, info.truncation
    assert info.profile == PROFILE
    expected_counts = {topic: count for topic in RATE_TOPICS} | {t: 1 for t in LATCHED_TOPICS}
    assert info.message_counts == expected_counts
    statistics = info.recorder_statistics()
    assert {topic: s.received for topic, s in statistics.items()} == expected_counts
    assert {topic: s.dropped for topic, s in statistics.items()} == {t: 0 for t in GRAPH_TYPES}
    for topic, type_name in GRAPH_TYPES.items():
        entry = info.topics[topic]
        assert (entry.type_name, entry.message_encoding, entry.schema_encoding) == (
            type_name, MESSAGE_ENCODING, SCHEMA_ENCODING_MSG)
        assert entry.definition == message_definition(type_name)[1]
        assert entry.type_hash.startswith('RIHS01_')
        assert [qos.reliability for qos in entry.offered_qos] == ['reliable']
        assert [qos.durability for qos in entry.offered_qos] == [
            'transient_local' if topic in LATCHED_TOPICS else 'volatile']
    joint_states = info.topics['/joint_states'].definition
    assert 'MSG: std_msgs/Header' in joint_states and 'MSG: builtin_interfaces/Time' in joint_states

    # Every message exactly as published, once, in order; header stamp -> publish time.
    expected = TrafficMessages(GRAPH_TYPES)
    recorded = read_topics(output)
    for topic in RATE_TOPICS:
        rows = recorded[topic]
        assert [row[1] for row in rows] == [stamp_ns(k, 1000.0) for k in range(count)], topic
        assert all(before <= row[0] <= after for row in rows), topic
        for k, (_, _, message) in enumerate(rows):
            assert message == expected.at(topic, k, 1000.0), (topic, k)
    [(log_time, publish_time, description)] = recorded['/robot_description']
    assert publish_time == log_time  # no header: publish time is the receive time
    assert description == expected.templates['/robot_description']

    # An independent decoder, from the schema text alone, reads the same values.
    decoded = {topic: [] for topic in GRAPH_TYPES}
    with open(output, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_summary().statistics.message_count == sum(expected_counts.values())
        for _, channel, _, message in reader.iter_decoded_messages():
            decoded[channel.topic].append(message)
    for topic, rows in recorded.items():
        assert len(decoded[topic]) == len(rows)
        for k, ((_, _, ours), theirs) in enumerate(zip(rows, decoded[topic])):
            assert_same_values(ours, theirs, f'{topic}[{k}]')


def test_drops_are_counted_from_sequence_numbers(processes, tmp_path):
    """A recorder with a one-message queue under a burst loses messages and counts each one."""
    count = 3000
    output = tmp_path / 'starved.mcap'
    recorder = start_recorder(processes, output, queue_depth=1)
    publish(count, '--rate', '100000')
    assert recorder.stop(timeout=30.0, sig=signal.SIGINT) == 0, recorder.log()   # after a burst, on a loaded machine
    info = read_info(output)
    statistics = info.recorder_statistics()
    sequences = {}
    for message in iter_messages(output, list(RATE_TOPICS)):
        sequences.setdefault(message.topic, []).append(message.sequence)
    for topic, numbers in sequences.items():
        assert numbers == sorted(set(numbers)), topic
        gaps = sum(b - a - 1 for a, b in zip(numbers, numbers[1:]))
        assert statistics[topic].received == info.message_counts[topic] == len(numbers)
        assert statistics[topic].sequence_gaps == gaps, topic
        # the last message always arrives; losses before the first received one are not gaps
        assert numbers[-1] == count
        assert len(numbers) + gaps + numbers[0] - 1 == count, topic
    assert sum(statistics[topic].dropped for topic in RATE_TOPICS) > 0
    assert 'dropped messages per topic' in recorder.log()


def test_sigterm_finishes_a_recording_of_chosen_topics(processes, tmp_path):
    output = tmp_path / 'chosen.mcap'
    recorder = start_recorder(processes, output, topics=['/joint_states', '/rosout'])
    publish(500, '--topics', '/joint_states', '/fl/samples', '--await', '/joint_states')
    assert recorder.stop(timeout=10.0, sig=signal.SIGTERM) == 0, recorder.log()
    with open(output, 'rb') as stream:  # the mcap library reads summary and footer
        summary = make_reader(stream).get_summary()
    assert sorted(channel.topic for channel in summary.channels.values()) == [
        '/joint_states', '/rosout']
    info = read_info(output)
    assert info.finished and info.message_counts['/joint_states'] == 500
    assert info.topics['/rosout'].type_name == 'rcl_interfaces/msg/Log'
    assert info.message_counts['/rosout'] >= 1  # the recorder's own log lines
    assert info.recorder_statistics()['/joint_states'].received == 500


def complete_chunk_messages(path):
    """Messages in the complete chunks of a cut file, counted with the mcap library's parser."""
    data = path.read_bytes()
    position, total = 8, 0
    while position + 9 <= len(data):
        opcode, length = struct.unpack_from('<BQ', data, position)
        end = position + 9 + length
        if end > len(data):
            break
        if opcode == 0x06:  # chunk
            chunk = Chunk.read(ReadDataStream(io.BytesIO(data[position + 9:end])))
            total += sum(type(record).__name__ == 'Message'
                         for record in breakup_chunk(chunk, validate_crc=True))
        position = end
    return total


def test_sigkill_leaves_every_closed_chunk_readable(processes, tmp_path):
    output = tmp_path / 'killed.mcap'
    recorder = start_recorder(processes, output, chunk_size=65536, flush_period=0.25)
    publisher = subprocess.Popen(python_script('publish_graph_traffic.py') + ['10000'],
                                 stdout=subprocess.PIPE, text=True)
    try:
        assert publisher.stdout.readline().strip() == 'publishing'
        time.sleep(2.0)
        recorder.popen.kill()
        recorder.popen.wait(10.0)
    finally:
        publisher.terminate()
        publisher.wait(30.0)
    info = read_info(output)
    assert not info.finished and 'footer' in info.truncation
    assert info.recorder_statistics() is None
    expected = complete_chunk_messages(output)
    assert info.message_count == expected > 1000
    # the recovered part is a gap-free prefix of every topic, and every message decodes
    recorded = read_topics(output)
    assert sum(len(rows) for rows in recorded.values()) == expected
    for topic in RATE_TOPICS:
        assert [row[1] for row in recorded[topic]] == [
            stamp_ns(k, 1000.0) for k in range(len(recorded[topic]))], topic


@pytest.mark.parametrize('parameters,complaint', [
    ({'compression': 'gzip'}, "compression 'gzip' is not one of"),
    ({'chunk_size': 10}, 'chunk_size out of range'),
    ({'queue_depth': 0}, 'queue_depth out of range'),
    ({'topics': ['joint_states']}, 'topics must be absolute'),
    ({'executor': 'threads'}, "executor 'threads' is not one of"),
    ({'discovery_period': 'often'}, "'discovery_period'"),
])
def test_invalid_parameters_are_refused(processes, tmp_path, parameters, complaint):
    output = tmp_path / 'never.mcap'
    recorder = processes('fl_sim', 'recorder', ros_arguments({'output': str(output),
                                                               **parameters}))
    recorder.popen.wait(30.0)
    assert recorder.returncode == 2, recorder.log()
    assert 'configuration refused' in recorder.log() and complaint in recorder.log()
    assert not output.exists()


def test_existing_output_is_never_overwritten(processes, tmp_path):
    output = tmp_path / 'precious.mcap'
    output.write_bytes(b'precious')
    recorder = processes('fl_sim', 'recorder', ros_arguments({'output': str(output)}))
    recorder.popen.wait(30.0)
    assert recorder.returncode == 2 and 'never overwrites' in recorder.log()
    assert output.read_bytes() == b'precious'


def test_finishing_writes_what_the_subscriptions_hold_though_no_executor_took_it(ros_node,
                                                                                 tmp_path):
    """The executor never spins here: every message reaches the file through take_remaining."""
    output = tmp_path / 'held.mcap'
    publisher = ros_node.create_publisher(JointState, '/held', 10)
    recorder = RecorderNode(context=ros_node.context, parameter_overrides=[
        Parameter('output', value=str(output)), Parameter('topics', value=['/held'])])
    try:
        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            recorder.discover()
            time.sleep(0.05)
        assert publisher.get_subscription_count() == 1
        for k in range(5):
            publisher.publish(JointState(name=[f'joint_{k}']))
        assert publisher.wait_for_all_acked(Duration(seconds=10))
        assert recorder.take_remaining() == 5
        assert recorder.take_remaining() == 0
    finally:
        recorder.destroy_node()   # finishes the bag
    info = read_info(output)
    assert info.finished and info.message_counts == {'/held': 5}
    assert info.recorder_statistics()['/held'].received == 5
    assert [msg.name for _, _, msg in read_topics(output, ['/held'])['/held']] == [
        [f'joint_{k}'] for k in range(5)]
