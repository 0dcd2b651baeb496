"""Reading a bag record by record, finished or cut short: :func:`read_info`,
:func:`iter_messages`, :func:`read_topics`."""

import heapq
import importlib
import io
import struct
import zlib
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Callable, Dict, Iterable, Iterator, List, Mapping, NamedTuple, Optional, Tuple

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Metadata, Schema

from .conventions import PROFILE, BagError, PathLike
from .definitions import split_type_name
from .qos import OfferedQos, qos_profiles_from_yaml
from .recorder_statistics import RECORDER_STATISTICS, TopicStatistics, parse_statistics_metadata

_MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEAD = struct.Struct('<BQ')
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
_CHUNK_TIMES = struct.Struct('<QQ')


class RawMessage(NamedTuple):
    topic: str
    log_time: int      # [ns]
    publish_time: int  # [ns]
    data: bytes        # CDR, encapsulation header included
    sequence: int


@dataclass(frozen=True)
class TopicInfo:
    """One channel of the bag."""

    name: str
    type_name: str
    channel_id: int
    message_encoding: str
    schema_encoding: str
    definition: str
    offered_qos: Tuple[OfferedQos, ...]
    type_hash: str


@dataclass
class BagInfo:
    """What :func:`read_info` learns from one pass over a bag.

    ``truncation`` is None for a finished file (footer and closing magic present), else why
    reading stopped; everything before that point (all complete chunks) is counted.
    """

    path: Path
    size_bytes: int
    profile: str = ''
    library: str = ''
    topics: Dict[str, TopicInfo] = field(default_factory=dict)
    message_counts: Dict[str, int] = field(default_factory=dict)
    first_log_time: Dict[str, int] = field(default_factory=dict)
    last_log_time: Dict[str, int] = field(default_factory=dict)
    chunk_count: int = 0
    metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)
    truncation: Optional[str] = None
    readable_bytes: int = 0
    # log-time start of each unit (chunk, or message outside chunks) in file order
    unit_start_times: List[int] = field(default_factory=list, repr=False)

    @property
    def finished(self) -> bool:
        return self.truncation is None

    @property
    def message_count(self) -> int:
        return sum(self.message_counts.values())

    @property
    def start_ns(self) -> Optional[int]:
        return min(self.first_log_time.values(), default=None)

    @property
    def end_ns(self) -> Optional[int]:
        return max(self.last_log_time.values(), default=None)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9

    def recorder_statistics(self) -> Optional[Dict[str, TopicStatistics]]:
        """Per-topic statistics of the recorder, None if the recording did not finish."""
        data = self.metadata.get(RECORDER_STATISTICS)
        return None if data is None else parse_statistics_metadata(data)


class _Walk:
    """One pass over an MCAP file in file order, tolerant of a truncated tail.

    Iterating yields ``(channel, sequence, log_time, publish_time, data)`` per message and
    ``None`` at the end of each unit (chunk, or message outside chunks). Schemas, channels,
    metadata, header, footer and the truncation point are collected on the way.
    """

    def __init__(self, path: PathLike, limit: Optional[int] = None) -> None:
        self.path = Path(path)
        self.size = self.path.stat().st_size if limit is None else limit
        self.header: Optional[Header] = None
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.metadata: Dict[str, Dict[str, str]] = {}
        self.truncation: Optional[str] = None
        self.readable_bytes = 0
        self.chunk_count = 0

    def __iter__(self) -> Iterator[Optional[tuple]]:
        with open(self.path, 'rb') as stream:
            if stream.read(len(_MAGIC)) != _MAGIC:
                raise BagError(f'{self.path}: not an MCAP file (no MCAP magic at the start)')
            position = len(_MAGIC)
            while True:
                if position + _RECORD_HEAD.size > self.size:
                    self.truncation = (f'file ends at byte {self.size} without a footer '
                                       f'(last complete record ends at byte {position})')
                    break
                opcode, length = _RECORD_HEAD.unpack(stream.read(_RECORD_HEAD.size))
                end = position + _RECORD_HEAD.size + length
                if end > self.size:
                    self.truncation = (f'record (opcode 0x{opcode:02x}) at byte {position} '
                                       f'needs {length} bytes, the file ends at byte {self.size}')
                    break
                body = stream.read(length)
                try:
                    yield from self._record(opcode, body)
                except BagError as error:
                    self.truncation = f'record at byte {position}: {error}'
                    break
                position = end
                self.readable_bytes = position
                if opcode == Opcode.FOOTER:
                    if stream.read(len(_MAGIC)) != _MAGIC:
                        self.truncation = 'footer not followed by the closing MCAP magic'
                    else:
                        self.readable_bytes = position + len(_MAGIC)
                    break

    def _record(self, opcode: int, body: bytes) -> Iterator[Optional[tuple]]:
        if opcode == Opcode.MESSAGE:
            yield self._message(body, 0, len(body))
            yield None
        elif opcode == Opcode.CHUNK:
            yield from self._chunk(body)
        elif opcode == Opcode.HEADER:
            self.header = Header.read(_stream(body))
        elif opcode == Opcode.METADATA:
            metadata = Metadata.read(_stream(body))
            self.metadata[metadata.name] = metadata.metadata
        else:
            self._definition_record(opcode, body)

    def _definition_record(self, opcode: int, body: bytes) -> None:
        if opcode == Opcode.SCHEMA:
            schema = Schema.read(_stream(body))
            self.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(_stream(body))
            self.channels[channel.id] = channel

    def _message(self, data: bytes, start: int, end: int) -> tuple:
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, start)
        if channel_id not in self.channels:
            raise BagError(f'message on channel {channel_id} before its channel record')
        return channel_id, sequence, log_time, publish_time, data[start + _MESSAGE_HEAD.size:end]

    def _chunk(self, body: bytes) -> Iterator[Optional[tuple]]:
        """A chunk's messages, all or none: a chunk that does not parse completely is lost."""
        data = _chunk_records(Chunk.read(_stream(body)))
        messages = []
        position, size = 0, len(data)
        while position < size:
            if position + _RECORD_HEAD.size > size:
                raise BagError('chunk ends inside a record header')
            opcode, length = _RECORD_HEAD.unpack_from(data, position)
            start = position + _RECORD_HEAD.size
            position = start + length
            if position > size:
                raise BagError('chunk ends inside a record')
            if opcode == Opcode.MESSAGE:
                messages.append(self._message(data, start, position))
            else:
                self._definition_record(opcode, data[start:position])
        self.chunk_count += 1
        yield from messages
        if messages:
            yield None


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _chunk_records(chunk: Chunk) -> bytes:
    """Decompressed records of a chunk, checked against its CRC."""
    try:
        if chunk.compression == 'zstd':
            data = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == 'lz4':
            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == '':
            data = chunk.data
        else:
            raise BagError(f'chunk compression {chunk.compression!r} is not supported')
    except (zstandard.ZstdError, RuntimeError) as error:
        raise BagError(f'chunk does not decompress ({chunk.compression}): {error}') from error
    if len(data) != chunk.uncompressed_size:
        raise BagError(f'chunk holds {len(data)} bytes, its header says {chunk.uncompressed_size}')
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise BagError('chunk CRC mismatch')
    return data


def _topic_info(channel: Channel, schemas: Mapping[int, Schema]) -> TopicInfo:
    schema = schemas.get(channel.schema_id)
    return TopicInfo(
        name=channel.topic, type_name=schema.name if schema else '', channel_id=channel.id,
        message_encoding=channel.message_encoding,
        schema_encoding=schema.encoding if schema else '',
        definition=schema.data.decode('utf-8') if schema else '',
        offered_qos=tuple(qos_profiles_from_yaml(channel.metadata.get('offered_qos_profiles', ''))),
        type_hash=channel.metadata.get('topic_type_hash', ''))


def _check_profile(walk: _Walk) -> None:
    if walk.header is not None and walk.header.profile != PROFILE:
        raise BagError(f'{walk.path}: MCAP profile {walk.header.profile!r}, not a ROS 2 bag '
                       f'(profile {PROFILE!r})')


def read_info(path: PathLike) -> BagInfo:
    """Topics, per-topic counts and log-time ranges, metadata and truncation, in one pass."""
    walk = _Walk(path)
    info = BagInfo(path=walk.path, size_bytes=walk.size)
    counts: Dict[int, int] = {}
    first: Dict[int, int] = {}
    last: Dict[int, int] = {}
    unit_start = None
    for item in walk:
        if item is None:
            info.unit_start_times.append(unit_start)
            unit_start = None
            continue
        channel_id, log_time = item[0], item[2]
        counts[channel_id] = counts.get(channel_id, 0) + 1
        if channel_id not in first or log_time < first[channel_id]:
            first[channel_id] = log_time
        if channel_id not in last or log_time > last[channel_id]:
            last[channel_id] = log_time
        unit_start = log_time if unit_start is None else min(unit_start, log_time)
    _check_profile(walk)
    if walk.header is not None:
        info.profile, info.library = walk.header.profile, walk.header.library
    for channel in walk.channels.values():
        topic = _topic_info(channel, walk.schemas)
        info.topics[topic.name] = topic
        info.message_counts[topic.name] = counts.get(channel.id, 0)
        if channel.id in first:
            info.first_log_time[topic.name] = first[channel.id]
            info.last_log_time[topic.name] = last[channel.id]
    info.chunk_count = walk.chunk_count
    info.metadata = walk.metadata
    info.truncation = walk.truncation
    info.readable_bytes = walk.readable_bytes
    return info


def _select(available: Iterable[str], topics: Optional[Iterable[str]], path: Path) -> set:
    available = set(available)
    if topics is None:
        return available
    wanted = set(topics)
    missing = wanted - available
    if missing:
        raise BagError(f'{path}: no topic {", ".join(sorted(missing))} in the bag; it has '
                       f'{", ".join(sorted(available)) or "no topics"}')
    return wanted


def iter_messages(path: PathLike, topics: Optional[Iterable[str]] = None,
                  info: Optional[BagInfo] = None) -> Iterator[RawMessage]:
    """Raw messages of ``topics`` (default all) in log-time order (ties: file order).

    Streams: a message is held only until no later chunk can hold an earlier one, so memory
    stays at about one chunk for a bag recorded in time order. ``info`` (from
    :func:`read_info` of the same file) saves the first pass.
    """
    info = info or read_info(path)
    selected = {topic.channel_id: topic.name
                for topic in info.topics.values()
                if topic.name in _select(info.topics, topics, info.path)}
    # earliest log time of every unit from index i on, and +inf past the end
    later_start = [float('inf')] * (len(info.unit_start_times) + 1)
    for index in range(len(info.unit_start_times) - 1, -1, -1):
        later_start[index] = min(info.unit_start_times[index], later_start[index + 1])
    pending: list = []
    order = 0
    unit = 0
    for item in _Walk(path, limit=info.readable_bytes):
        if item is None:
            unit += 1
            while pending and pending[0][0] <= later_start[unit]:
                yield heapq.heappop(pending)[2]
            continue
        channel_id, sequence, log_time, publish_time, data = item
        topic = selected.get(channel_id)
        if topic is not None:
            heapq.heappush(pending, (log_time, order,
                                     RawMessage(topic, log_time, publish_time, data, sequence)))
            order += 1
    while pending:
        yield heapq.heappop(pending)[2]


Decoder = Callable[[bytes, str], object]


def message_class(type_name: str) -> type:
    """The generated Python class of ``pkg/msg/Type`` (imports ``pkg.msg``)."""
    package, namespace, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.{namespace}'), name)
    except (ImportError, AttributeError) as error:
        raise BagError(f'message type {type_name} is not installed: {error}') from error


def rclpy_decoder() -> Decoder:
    """``decode(data, type_name)`` with ``rclpy.serialization.deserialize_message``."""
    from rclpy.serialization import deserialize_message

    classes: Dict[str, type] = {}

    def decode(data: bytes, type_name: str) -> object:
        message_type = classes.get(type_name)
        if message_type is None:
            message_type = classes[type_name] = message_class(type_name)
        return deserialize_message(data, message_type)

    return decode


TimedMessage = Tuple[int, int, object]  # (log_time_ns, publish_time_ns, message)


def read_topics(path: PathLike, topics: Optional[Iterable[str]] = None,
                decode: Optional[Decoder] = None) -> Dict[str, List[TimedMessage]]:
    """Per topic (default all), ``[(log_time_ns, publish_time_ns, message), …]`` in log-time
    order; ``decode(data, type_name)`` makes the message (default :func:`rclpy_decoder`; pass
    ``lambda data, _: data`` for the raw bytes). One pass, no cross-topic merge."""
    walk = _Walk(path)
    raw: Dict[int, list] = {}
    for item in walk:
        if item is not None:
            raw.setdefault(item[0], []).append(item[2:5])
    _check_profile(walk)
    infos = {channel.topic: _topic_info(channel, walk.schemas)
             for channel in walk.channels.values()}
    decode = decode or rclpy_decoder()
    result = {}
    for name in sorted(_select(infos, topics, walk.path)):
        rows = raw.get(infos[name].channel_id, [])
        if any(rows[i][0] > rows[i + 1][0] for i in range(len(rows) - 1)):
            rows.sort(key=itemgetter(0))
        type_name = infos[name].type_name
        result[name] = [(log_time, publish_time, decode(data, type_name))
                        for log_time, publish_time, data in rows]
    return result
