"""BagWriter's message path (fl_sim.bag.chunk_buffer): the file is byte for byte what mcap's own
``Writer.add_message`` writes for the same calls; the mcap library (with the summary and without)
and this package read it; message indexes point at their messages; bags cut short, metadata,
publish stamps, and writes refused without harm to the bag."""

import functools
import io
import os
import random
import struct
import threading
from collections import Counter

import lz4.frame
import mcap.writer
import pytest
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from fl_learning.cdr import leading_stamp_ns
from fl_sim.bag import (COMPRESSIONS, RECORDER_STATISTICS, BagWriter, TopicStatistics,
                        iter_messages, read_info, read_topics, statistics_metadata)
from fl_sim.bag import chunk_buffer
from fl_sim.bag.chunk_buffer import VERIFIED_MCAP_VERSION, McapWriterMismatch

T0 = 1_700_000_000_000_000_000  # [ns]
CHUNK_SIZES = [1, 700, 1 << 20]  # a chunk per message, a few messages per chunk, one chunk
DECOMPRESS = {'': bytes, 'lz4': lz4.frame.decompress, 'zstd': zstandard.decompress}


# ------------------------------------------------------------------------------------------------
# mcap's Writer with and without the ChunkBuffer
# ------------------------------------------------------------------------------------------------

def write_raw(fast, chunk_size, compression, count=600):
    """Four channels in random order (one registered among the messages, with a second schema),
    metadata and flushes among the messages, sizes 0 B to 2 kB, distinct log times in random
    order, extreme sequences. Returns the file and the messages as (channel, sequence, log
    time, publish time, data) in writing order."""
    stream = io.BytesIO()
    writer = Writer(stream, chunk_size=chunk_size, compression=compression)
    add = chunk_buffer.install(writer).add_message if fast else writer.add_message
    writer.start(profile='ros2', library='test')
    schema = writer.register_schema('pkg/msg/A', 'ros2msg', b'int32 a')
    channels = [writer.register_channel(f'/t{i}', 'cdr', schema, {'i': str(i)})
                for i in range(3)]
    rng = random.Random(7)
    log_times = rng.sample(range(T0, T0 + 10 * count), count)
    written = []
    for k, log_time in enumerate(log_times):
        if k == count // 3:
            late = writer.register_schema('pkg/msg/B', 'ros2msg', b'string b')
            channels.append(writer.register_channel('/late', 'cdr', late))
        if k == count // 2:
            writer.add_metadata('middle', {'k': str(k)})
        if k in (count // 2 + 1, count // 2 + 2):  # the second flush has nothing to close
            writer.flush()
        size = 2000 if k % 97 == 0 else rng.randrange(300)
        message = (rng.choice(channels), rng.choice([0, k, 2**32 - 1]), log_time,
                   rng.randrange(2**63), bytes(rng.getrandbits(8) for _ in range(size)))
        add(message[0], message[2], message[4], message[3], message[1])
        written.append(message)
    writer.add_metadata('end', {'count': str(count)})
    writer.finish()
    return stream.getvalue(), written


def mcap_content(data):
    """What the mcap library reads from a finished file: the summary, the metadata and the
    messages, through the chunk indexes (log-time order) and record by record (file order)."""
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    summary = reader.get_summary()
    indexed = [(channel.id, message.sequence, message.log_time, message.publish_time,
                message.data) for _, channel, message in reader.iter_messages()]
    streamed = [(message.channel_id, message.sequence, message.log_time, message.publish_time,
                 message.data) for _, _, message in NonSeekingReader(
                     io.BytesIO(data), validate_crcs=True).iter_messages(log_time_order=False)]
    return {'header': reader.get_header(), 'statistics': summary.statistics,
            'schemas': summary.schemas, 'channels': summary.channels,
            'chunk_indexes': summary.chunk_indexes, 'metadata': list(reader.iter_metadata()),
            'indexed': indexed, 'streamed': streamed}


def check_message_indexes(data):
    """Every chunk's message index entries point at its messages, one entry per message; returns
    the number of entries."""
    entries = 0
    for index in make_reader(io.BytesIO(data)).get_summary().chunk_indexes:
        start = index.chunk_start_offset + 9  # past opcode and record length
        chunk = Chunk.read(ReadDataStream(io.BytesIO(
            data[start:index.chunk_start_offset + index.chunk_length])))
        records = DECOMPRESS[chunk.compression](chunk.data)
        in_chunk = []
        for channel_id, offset in index.message_index_offsets.items():
            assert (data[offset], channel_id) == (Opcode.MESSAGE_INDEX, channel_id)
            message_index = MessageIndex.read(ReadDataStream(io.BytesIO(data[offset + 9:])))
            assert message_index.channel_id == channel_id
            for log_time, position in message_index.records:
                (length,) = struct.unpack_from('<Q', records, position + 1)
                assert records[position] == Opcode.MESSAGE
                message = Message.read(ReadDataStream(io.BytesIO(
                    records[position + 9:position + 9 + length])), length)
                assert (message.channel_id, message.log_time) == (channel_id, log_time)
                in_chunk.append(log_time)
        assert (min(in_chunk), max(in_chunk)) == (index.message_start_time,
                                                  index.message_end_time)
        assert index.uncompressed_size == len(records)
        entries += len(in_chunk)
    return entries


@pytest.mark.parametrize('compression', list(CompressionType))
@pytest.mark.parametrize('chunk_size', CHUNK_SIZES)
def test_chunk_buffer_writes_the_bytes_of_add_message(compression, chunk_size):
    plain, written = write_raw(False, chunk_size, compression)
    fast, fast_written = write_raw(True, chunk_size, compression)
    assert fast_written == written
    content = mcap_content(fast)
    assert content == mcap_content(plain)
    assert fast == plain
    # and what was written, independently of the library's writer
    assert content['streamed'] == written
    assert content['indexed'] == sorted(written, key=lambda message: message[2])
    statistics = content['statistics']
    assert statistics.message_count == len(written) == check_message_indexes(fast)
    assert dict(statistics.channel_message_counts) == Counter(m[0] for m in written)
    assert (statistics.message_start_time, statistics.message_end_time) == (
        min(m[2] for m in written), max(m[2] for m in written))
    assert (statistics.chunk_count, statistics.channel_count, statistics.schema_count,
            statistics.metadata_count) == (len(content['chunk_indexes']), 4, 2, 2)
    if chunk_size < 1 << 20:
        assert statistics.chunk_count > 10


def test_mcap_version_is_the_verified_one():
    assert mcap.writer.__version__ == VERIFIED_MCAP_VERSION, (
        'mcap changed: check fl_sim.bag.chunk_buffer against the new Writer and ChunkBuilder '
        '(the private state its docstring lists), then update VERIFIED_MCAP_VERSION')


def test_install_refuses_a_writer_it_does_not_fit():
    with pytest.raises(McapWriterMismatch, match='NoneType'):
        chunk_buffer.install(Writer(io.BytesIO(), use_chunking=False))
    writer = Writer(io.BytesIO())
    writer.start()
    writer.register_schema('pkg/msg/A', 'ros2msg', b'int32 a')
    with pytest.raises(McapWriterMismatch, match='open chunk'):
        chunk_buffer.install(writer)


# ------------------------------------------------------------------------------------------------
# BagWriter, against BagWriter on mcap's plain add_message
# ------------------------------------------------------------------------------------------------

TOPICS = {  # topic -> type; /odd has no installed definition
    '/joint_states': 'sensor_msgs/msg/JointState', '/clock': 'rosgraph_msgs/msg/Clock',
    '/chatter': 'std_msgs/msg/String', '/odd': 'no_such_package_xyz/msg/Thing'}


def plain_bag_writer(monkeypatch, path, **options):
    """A BagWriter that adds each message through mcap's ``Writer.add_message`` (as before the
    ChunkBuffer): ``install`` hands back the writer itself."""
    with monkeypatch.context() as patch:
        patch.setattr(chunk_buffer, 'install', lambda writer, close_chunk=None: writer)
        return BagWriter(path, **options)


@functools.lru_cache(maxsize=None)  # once: rclpy leaves CDR padding bytes uninitialised
def payload(topic, k):
    if topic == '/joint_states':
        message = JointState(name=[f'iiwa_joint_{j}' for j in range(1, 8)],
                             position=[k * 0.001 * j for j in range(7)], velocity=[0.5] * 7,
                             effort=[-k * 0.01] * 7)
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(T0 + k * 997, 10**9)
        return serialize_message(message)
    if topic == '/clock':
        message = Clock()
        message.clock.sec, message.clock.nanosec = divmod(k * 1_000_003, 10**9)
        return serialize_message(message)
    if topic == '/chatter':
        return serialize_message(String(data='x' * (k % 50)))
    return b'\x00\x01\x00\x00' + struct.pack('<iI', k, 0)  # looks stamped, is not known to be


def record(bag, count, flush_at=None):
    """The recorder's calls: /odd added among the messages, the others interleaved at random,
    some with a publish time given, metadata in the middle and at the end. Returns the expected
    (topic, log time, publish time, data, sequence) in writing order."""
    rng = random.Random(3)
    channels = {topic: bag.add_topic(topic, type_name)
                for topic, type_name in TOPICS.items() if topic != '/odd'}
    written = []
    for k in range(count):
        if k == count // 4:
            channels['/odd'] = bag.add_topic('/odd', TOPICS['/odd'])
        if k == count // 2:
            bag.add_metadata('fl_sim.test', {'k': str(k)})
        if k == flush_at:
            bag.flush()
        topic = rng.choice(list(channels))
        data = payload(topic, k)
        log_time = T0 + k * 1000 + rng.randrange(-3000, 3000)
        if k % 5 == 0:
            publish_time = log_time - 7
            bag.write(channels[topic], log_time, data, publish_time, sequence=k)
        else:
            stamp = leading_stamp_ns(data) if topic in ('/joint_states', '/clock') else None
            publish_time = log_time if stamp is None else stamp
            bag.write(channels[topic], log_time, data, sequence=k)
        written.append((topic, log_time, publish_time, data, k))
    return written


STATISTICS = {'/joint_states': TopicStatistics(received=5, sequence_gaps=1)}


@pytest.mark.parametrize('background', [False, True])
@pytest.mark.parametrize('compression', sorted(COMPRESSIONS))
@pytest.mark.parametrize('chunk_size', CHUNK_SIZES)
def test_bag_is_the_bag_of_plain_add_message(tmp_path, monkeypatch, compression, chunk_size,
                                             background):
    files = {}
    for name in ('plain', 'fast'):
        path = files[name] = tmp_path / f'{name}.mcap'
        options = {'chunk_size': chunk_size, 'compression': compression}
        bag = (plain_bag_writer(monkeypatch, path, **options) if name == 'plain'
               else BagWriter(path, background=background, **options))
        with bag:
            written = record(bag, 500, flush_at=200)
            bag.add_metadata(RECORDER_STATISTICS, statistics_metadata(STATISTICS))
    assert files['fast'].read_bytes() == files['plain'].read_bytes()
    by_time = sorted(written, key=lambda message: message[1])
    assert [tuple(m) for m in iter_messages(files['fast'])] == by_time
    info = read_info(files['fast'])
    assert info.finished
    assert info.message_counts == Counter(m[0] for m in written)
    assert (info.start_ns, info.end_ns) == (by_time[0][1], by_time[-1][1])
    assert info.metadata['fl_sim.test'] == {'k': '250'}
    assert info.recorder_statistics() == STATISTICS
    content = mcap_content(files['fast'].read_bytes())
    assert info.chunk_count == content['statistics'].chunk_count == len(content['chunk_indexes'])
    assert content['statistics'].message_count == check_message_indexes(
        files['fast'].read_bytes()) == len(written)
    topics = {channel_id: channel.topic for channel_id, channel in content['channels'].items()}
    assert [(topics[m[0]], m[2], m[3], m[4], m[1]) for m in content['streamed']] == written
    rows = read_topics(files['fast'], decode=lambda data, _: data)
    for topic in TOPICS:
        assert rows[topic] == [(m[1], m[2], m[3]) for m in by_time if m[0] == topic]


def test_bag_cut_short_is_the_plain_bag_up_to_the_last_closed_chunk(tmp_path, monkeypatch):
    paths = {name: tmp_path / f'{name}.mcap' for name in ('plain', 'fast')}
    bags = {'plain': plain_bag_writer(monkeypatch, paths['plain'], chunk_size=8000),
            'fast': BagWriter(paths['fast'], chunk_size=8000)}
    more = [(channel, T0 + 10**9 + k, b'\x00\x01\x00\x00' + bytes(20))
            for k, channel in enumerate([1, 2, 3] * 3)]
    for bag in bags.values():
        written = record(bag, 300)
        bag.flush()
        for channel, log_time, data in more:  # into the open chunk only
            bag.write(channel, log_time, data)
    cut = paths['fast'].read_bytes()  # as after SIGKILL: no last chunk, no summary, no footer
    assert cut == paths['plain'].read_bytes()
    for bag in bags.values():
        bag.close()
    assert paths['fast'].read_bytes() == paths['plain'].read_bytes()
    assert paths['fast'].read_bytes().startswith(cut)
    killed = tmp_path / 'killed.mcap'
    killed.write_bytes(cut)
    info = read_info(killed)
    assert not info.finished and 'without a footer' in info.truncation
    assert info.readable_bytes == len(cut)
    assert info.message_count == len(written)
    assert [tuple(m) for m in iter_messages(killed)] == sorted(written, key=lambda m: m[1])
    streamed = []
    with pytest.raises(EndOfFile):  # the mcap library reads record by record to the cut
        for item in StreamReader(io.BytesIO(cut), validate_crcs=True).records:
            if isinstance(item, Message):
                streamed.append((item.log_time, item.publish_time, item.data, item.sequence))
    assert streamed == [m[1:] for m in written]
    finished = read_info(paths['fast'])
    assert finished.finished and finished.message_count == len(written) + len(more)


def test_publish_time_is_the_leading_stamp_of_any_encapsulation(tmp_path):
    le, be = struct.Struct('<iI'), struct.Struct('>iI')
    payloads = [
        b'', b'\x00\x01', b'\x00\x01\x00\x00' + le.pack(5, 6)[:7],  # too short
        b'\x00\x01\x00\x00' + le.pack(5, 6), b'\x00\x01\x00\x00' + le.pack(0, 0) + b'rest',
        b'\x00\x01\x00\x00' + le.pack(2**31 - 1, 999_999_999),
        b'\x00\x01\x00\x00' + le.pack(-1, 6), b'\x00\x01\x00\x00' + le.pack(5, 10**9),
        b'\x00\x01\x00\x03' + le.pack(5, 6),  # encapsulation options
        b'\x00\x00\x00\x00' + be.pack(5, 6), b'\x00\x00\x00\x00' + be.pack(-5, 6),
        b'\x00\x07\x00\x00' + le.pack(7, 8), b'\x00\x06\x00\x00' + be.pack(7, 8),
        b'\x00\x02\x00\x00' + le.pack(5, 6), b'\x01\x00\x00\x00' + le.pack(5, 6),
        bytearray(b'\x00\x01\x00\x00' + le.pack(9, 9)),
        memoryview(b'\x00\x00\x00\x00' + be.pack(9, 10)),
    ]
    path = tmp_path / 'bag.mcap'
    with BagWriter(path, chunk_size=100) as bag:
        stamped = bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        unstamped = bag.add_topic('/chatter', 'std_msgs/msg/String')
        for k, data in enumerate(payloads):
            bag.write(stamped, T0 + 2 * k, data)
            bag.write(unstamped, T0 + 2 * k + 1, data)
    expected = []
    for k, data in enumerate(payloads):
        stamp = leading_stamp_ns(bytes(data))
        expected.append(('/joint_states', T0 + 2 * k, T0 + 2 * k if stamp is None else stamp,
                         bytes(data), 0))
        expected.append(('/chatter', T0 + 2 * k + 1, T0 + 2 * k + 1, bytes(data), 0))
    assert [tuple(m) for m in iter_messages(path)] == expected


def test_refused_write_leaves_the_bag_intact(tmp_path, monkeypatch):
    paths = {name: tmp_path / f'{name}.mcap' for name in ('plain', 'fast')}
    with plain_bag_writer(monkeypatch, paths['plain'], chunk_size=200) as plain, \
            BagWriter(paths['fast'], chunk_size=200) as fast:
        for bag in (plain, fast):
            channel = bag.add_topic('/chatter', 'std_msgs/msg/String')
            bag.write(channel, T0, b'\x00\x01\x00\x00first')
        for unknown in (0, 2, 99):
            with pytest.raises(ValueError, match=f'channel {unknown} is not registered'):
                fast.write(unknown, T0, b'\x00\x01\x00\x00')
        for log_time, sequence in ((-1, 0), (2**64, 0), (T0, 2**32)):
            with pytest.raises(struct.error):
                fast.write(channel, log_time, b'\x00\x01\x00\x00', sequence=sequence)
        with pytest.raises(TypeError):
            fast.write(channel, T0, 'not bytes')
        for bag in (plain, fast):
            for k in range(20):
                bag.write(channel, T0 + k, b'\x00\x01\x00\x00' + bytes(k))
    assert paths['fast'].read_bytes() == paths['plain'].read_bytes()
    assert read_info(paths['fast']).message_count == 21


def test_background_chunks_are_the_chunks_closed_at_once(tmp_path):
    """close_chunk seals where flush closes; the closing thread writes the same bytes, and
    flush waits for it."""
    paths = {background: tmp_path / f'{background}.mcap' for background in (False, True)}
    for background, path in paths.items():
        with BagWriter(path, chunk_size=4000, background=background) as bag:
            channel = bag.add_topic('/joint_states', TOPICS['/joint_states'])
            for k in range(400):
                bag.write(channel, T0 + k, payload('/joint_states', k))
                if k % 97 == 0:
                    bag.close_chunk()
                if k == 250:
                    bag.flush()
                    assert read_info(path).message_count == 251   # on disk at once
    assert paths[True].read_bytes() == paths[False].read_bytes()
    assert read_info(paths[True]).chunk_count > 400 * 250 // 4000


def test_a_failed_background_chunk_is_raised_and_the_bag_ends_before_it(tmp_path, monkeypatch):
    path = tmp_path / 'full.mcap'
    bag = BagWriter(path, chunk_size=2000, background=True)
    channel = bag.add_topic('/joint_states', TOPICS['/joint_states'])
    for k in range(50):
        bag.write(channel, T0 + k, payload('/joint_states', k))
    bag.flush()
    good = path.read_bytes()
    monkeypatch.setattr(os, 'write', lambda fd, data: (_ for _ in ()).throw(OSError(28, 'full')))
    with pytest.raises(OSError, match='could not be written'):
        for k in range(50, 500):
            bag.write(channel, T0 + k, payload('/joint_states', k))
        bag.flush()
    monkeypatch.undo()
    with pytest.raises(OSError):
        bag.close()
    assert path.read_bytes() == good
    info = read_info(path)
    assert not info.finished and info.message_count == 50


def test_the_chunk_closer_leaves_the_real_time_policy_of_the_thread_that_made_it(tmp_path):
    policies = {}

    def make_and_fill():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError:
            return
        bag = BagWriter(tmp_path / 'rt.mcap', chunk_size=2000, background=True)
        channel = bag.add_topic('/joint_states', TOPICS['/joint_states'])
        for k in range(100):
            bag.write(channel, T0 + k, payload('/joint_states', k))
        bag.flush()
        closer, = (t for t in threading.enumerate() if t.name == 'bag-chunks')
        policies.update(maker=os.sched_getscheduler(0),
                        closer=os.sched_getscheduler(closer.native_id))
        bag.close()

    maker = threading.Thread(target=make_and_fill)
    maker.start()
    maker.join()
    if not policies:
        pytest.skip('SCHED_FIFO is not permitted here')
    assert policies == {'maker': os.SCHED_FIFO, 'closer': os.SCHED_OTHER}
