"""Writing and reading bags: round trip, rosbag2 layout seen by the mcap library itself,
log-time order, and bags cut at any byte or corrupted (every complete chunk stays readable)."""

import struct

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from fl_sim.bag import (COMPRESSIONS, MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING_MSG,
                        BagError, BagWriter, OfferedQos, RawMessage, iter_messages,
                        message_definition, read_info, read_topics)

T0 = 1_700_000_000_000_000_000  # [ns], log time of the first message
LATCHED = OfferedQos(history='unknown', depth=0, durability='transient_local')
TOPICS = {  # topic -> (type, offered QoS, type hash)
    '/joint_states': ('sensor_msgs/msg/JointState', [OfferedQos()], 'RIHS01_' + 'ab' * 32),
    '/chatter': ('std_msgs/msg/String', [LATCHED, LATCHED], ''),
    '/clock': ('rosgraph_msgs/msg/Clock', [], ''),
}


def message(topic: str, k: int):
    if topic == '/joint_states':
        result = JointState(name=['j1', 'j2'], position=[k * 0.5, -k * 0.25])
        result.header.stamp.sec, result.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
        return result
    if topic == '/clock':
        result = Clock()
        result.clock.sec, result.clock.nanosec = divmod(k * 1_000_000, 10**9)
        return result
    return String(data=f'message {k} ü')


def write_bag(path, count=200, chunk_size=2000, compression='zstd', order=None):
    """Three topics, ``count`` messages each, message k of topic i logged at T0 + 3k + i µs.

    ``order`` permutes the writing order of the (k, topic) pairs. Returns the RawMessages in
    writing order.
    """
    pairs = [(k, topic) for k in range(count) for topic in TOPICS]
    if order is not None:
        pairs = [pairs[i] for i in order]
    written = []
    with BagWriter(path, chunk_size=chunk_size, compression=compression) as bag:
        channels = {topic: bag.add_topic(topic, type_name, qos, type_hash)
                    for topic, (type_name, qos, type_hash) in TOPICS.items()}
        for k, topic in pairs:
            data = serialize_message(message(topic, k))
            log_time = T0 + (3 * k + list(TOPICS).index(topic)) * 1000
            publish_time = log_time if topic == '/chatter' else k * 1_000_000
            bag.write(channels[topic], log_time, data, sequence=k)
            written.append(RawMessage(topic, log_time, publish_time, data, k))
    return written


@pytest.mark.parametrize('compression', sorted(COMPRESSIONS))
def test_round_trip(tmp_path, compression):
    path = tmp_path / 'bag.mcap'
    written = write_bag(path, compression=compression)
    info = read_info(path)
    assert info.finished and info.truncation is None
    assert (info.profile, info.readable_bytes) == (PROFILE, path.stat().st_size)
    assert info.message_counts == {topic: 200 for topic in TOPICS}
    assert info.chunk_count > 10
    for topic, (type_name, qos, type_hash) in TOPICS.items():
        entry = info.topics[topic]
        assert (entry.type_name, entry.message_encoding, entry.schema_encoding) == (
            type_name, MESSAGE_ENCODING, SCHEMA_ENCODING_MSG)
        assert entry.definition == message_definition(type_name)[1]
        assert (list(entry.offered_qos), entry.type_hash) == (qos, type_hash)
    assert (info.start_ns, info.end_ns) == (T0, T0 + (3 * 199 + 2) * 1000)
    # publish time: the header stamp (Clock: its clock), else the log time
    assert list(iter_messages(path)) == written
    decoded = read_topics(path)
    for topic in TOPICS:
        rows = decoded[topic]
        assert [row[2] for row in rows] == [message(topic, k) for k in range(200)]
        assert [row[:2] for row in rows] == [(m.log_time, m.publish_time)
                                             for m in written if m.topic == topic]
    raw = read_topics(path, ['/chatter'], decode=lambda data, type_name: (data, type_name))
    assert list(raw) == ['/chatter']
    assert raw['/chatter'][0][2] == (written[1].data, 'std_msgs/msg/String')


def test_mcap_library_reads_the_summary_and_decodes(tmp_path):
    path = tmp_path / 'bag.mcap'
    write_bag(path, count=50)
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        assert header.profile == 'ros2'
        assert summary.statistics.message_count == 150
        assert sorted(schema.name for schema in summary.schemas.values()) == sorted(
            type_name for type_name, _, _ in TOPICS.values())
        channels = {channel.topic: channel for channel in summary.channels.values()}
        assert channels['/chatter'].metadata['offered_qos_profiles'].count('transient_local') == 2
        assert channels['/joint_states'].metadata['topic_type_hash'] == TOPICS['/joint_states'][2]
        positions = [decoded.position for _, channel, _, decoded
                     in reader.iter_decoded_messages(topics=['/joint_states'])]
    assert positions == [[k * 0.5, -k * 0.25] for k in range(50)]


def test_never_overwrites(tmp_path):
    path = tmp_path / 'bag.mcap'
    path.write_bytes(b'precious')
    with pytest.raises(FileExistsError):
        BagWriter(path)
    assert path.read_bytes() == b'precious'


def test_iteration_is_in_log_time_order_across_chunks(tmp_path):
    path = tmp_path / 'bag.mcap'
    count = 60
    # reverse blocks of 20 messages: later chunks hold earlier times
    order = [i for block in range(0, 3 * count, 20)
             for i in reversed(range(block, min(block + 20, 3 * count)))]
    written = write_bag(path, count=count, chunk_size=600, order=order)
    by_time = sorted(written, key=lambda m: m.log_time)
    assert list(iter_messages(path)) == by_time
    assert [m.log_time for m in iter_messages(path, ['/clock'])] == [
        m.log_time for m in by_time if m.topic == '/clock']
    rows = read_topics(path, decode=lambda data, _: data)
    assert [row[2] for row in rows['/chatter']] == [m.data for m in by_time
                                                    if m.topic == '/chatter']


def chunk_ends(path):
    """(end offset, messages) of every chunk, from the summary, via the mcap library."""
    with open(path, 'rb') as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    return [(index.chunk_start_offset + index.chunk_length,
             index.message_start_time, index.message_end_time) for index in indexes]


def cut_copy(path, length, target):
    with open(path, 'rb') as source, open(target, 'wb') as sink:
        sink.write(source.read(length))
    return target


def test_bag_cut_at_any_byte_keeps_every_complete_chunk(tmp_path):
    path = tmp_path / 'bag.mcap'
    written = write_bag(path, count=100, chunk_size=1500)
    size = path.stat().st_size
    ends = chunk_ends(path)
    cuts = {8, 20, size - 1} | {end + delta for end, _, _ in ends for delta in (-1, 0, 1)}
    for cut in sorted(cuts):
        cut_path = cut_copy(path, cut, tmp_path / f'cut{cut}.mcap')
        complete = [(start, end) for chunk_end, start, end in ends if chunk_end <= cut]
        expected = [m for m in written if any(a <= m.log_time <= b for a, b in complete)]
        info = read_info(cut_path)
        assert not info.finished and info.truncation, cut
        assert info.message_count == len(expected), cut
        assert info.readable_bytes <= cut
        assert list(iter_messages(cut_path)) == expected, cut
    assert read_info(cut_copy(path, size - 1, tmp_path / 'x.mcap')).message_count == len(written)


def test_corrupt_chunk_ends_the_readable_part(tmp_path):
    path = tmp_path / 'bag.mcap'
    written = write_bag(path, count=100, chunk_size=1500, compression='none')
    ends = chunk_ends(path)
    data = bytearray(path.read_bytes())
    data[ends[3][0] - 5] ^= 0xFF  # inside the last message of chunk 3
    path.write_bytes(bytes(data))
    info = read_info(path)
    assert 'CRC' in info.truncation
    expected = [m for m in written if m.log_time <= ends[2][2]]
    assert info.message_count == len(expected)
    assert list(iter_messages(path)) == expected


def test_not_a_bag_and_unknown_topics_are_explicit(tmp_path):
    text = tmp_path / 'notes.mcap'
    text.write_text('not a bag at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        read_info(text)
    other = tmp_path / 'other.mcap'
    with open(other, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='x-custom', library='test')
        writer.finish()
    with pytest.raises(BagError, match="profile 'x-custom'"):
        read_info(other)
    bag = tmp_path / 'bag.mcap'
    write_bag(bag, count=3)
    with pytest.raises(BagError, match='no topic /nope in the bag; it has /chatter, /clock'):
        list(iter_messages(bag, ['/nope']))
    with pytest.raises(BagError, match='no topic /nope'):
        read_topics(bag, ['/joint_states', '/nope'])


def test_type_without_installed_definition_keeps_its_name(tmp_path):
    path = tmp_path / 'bag.mcap'
    with BagWriter(path) as bag:
        channel = bag.add_topic('/odd', 'no_such_package_xyz/msg/Thing')
        bag.write(channel, T0, b'\x00\x01\x00\x00' + struct.pack('<iI', 5, 0))
    info = read_info(path)
    assert (info.topics['/odd'].type_name, info.topics['/odd'].schema_encoding) == (
        'no_such_package_xyz/msg/Thing', '')
    # no definition: the publish time is the log time even if the bytes look stamped
    assert next(iter_messages(path)).publish_time == T0
