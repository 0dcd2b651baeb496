"""The open chunk of an mcap ``Writer``, appended to in about a microsecond per message.

mcap's ``Writer.add_message`` costs several microseconds of Python per message (a ``Message``
dataclass, statistics updates, a ``struct.pack`` and a ``BytesIO`` write per field, the seek that
patches the record length, the message-index bookkeeping), and the writer's ``ChunkBuilder`` then
encodes each message-index entry field by field when the chunk closes. A recorder that writes
inside a 1 kHz loop's publishers cannot afford that. :class:`ChunkBuffer` takes the place of the
writer's ``ChunkBuilder``: :meth:`ChunkBuffer.add_message` appends the Message record in one
``struct.pack`` (header and data joined) and one ``bytearray`` extend, and notes its
message-index entry (log time, offset in the chunk) per channel; the chunk's time range, its
message-index records and its messages' share of the statistics are worked out once, when the
writer closes the chunk. The writer still does everything else (schemas, channels, closing,
compressing and indexing chunks, metadata, the summary), so the file is byte for byte
what ``Writer.add_message`` writes for the same calls (``test_bag_writer``).

A full chunk can also be *sealed* (:meth:`ChunkBuffer.seal`): its records move to a buffer of
their own, which :func:`close_sealed` has the writer close later, in another thread, while
messages go on into an empty open chunk (fl_sim.bag.writer, ``background``). The file is the same.

This module is the one place that uses the writer's private state (mcap 1.6.0): its
name-mangled ``__chunk_builder`` (replaced), ``__statistics`` (each closed chunk's messages are
counted in) and ``__chunk_size``, and the order in which ``Writer.__finalize_chunk`` uses a
chunk builder (``num_messages``, ``end()``, ``message_start_time``, ``message_end_time``,
``message_indices``, ``reset()``). mcap is pinned (requirements.lock); a different version must be
checked against this list before :data:`VERIFIED_MCAP_VERSION` is updated.
"""

import struct
from typing import Callable, Dict, List, Optional, Set, Union

from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, Schema, Statistics
from mcap.writer import Writer

VERIFIED_MCAP_VERSION = '1.6.0'

# Message record: opcode, record length, channel id, sequence, log time, publish time; then data.
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
_MESSAGE_FIXED = _MESSAGE_HEAD.size - 9   # record length without the data
_MESSAGE = int(Opcode.MESSAGE)
_pack_message_head = _MESSAGE_HEAD.pack
# Message index record: opcode, record length, channel id, entries length; then the entries.
_INDEX_HEAD = struct.Struct('<BQHI')
_INDEX_FIXED = _INDEX_HEAD.size - 9
_INDEX_ENTRY_SIZE = 16   # uint64 log time, uint64 offset in the chunk

Bytes = Union[bytes, bytearray, memoryview]


class McapWriterMismatch(RuntimeError):
    """The installed mcap ``Writer`` is not laid out as :class:`ChunkBuffer` expects."""


class _EncodedRecord:
    """A record already encoded; the writer writes it with ``write(record_builder)``."""

    __slots__ = ('_data',)

    def __init__(self, data: bytes) -> None:
        self._data = data

    def write(self, stream: RecordBuilder) -> None:
        stream.write(self._data)


def _encode(record: Union[Schema, Channel]) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class ChunkBuffer:
    """The records of a writer's open chunk, in place of its ``ChunkBuilder``; see the module.

    Made by :func:`install`. Messages go in through :meth:`add_message` only (the writer's own
    ``add_message`` hands over a ``Message`` record, which this class does not take). The
    statistics of a chunk's messages reach the writer when the chunk is closed, which every
    ``flush`` and ``finish`` does before anything reads them.
    """

    def __init__(self, statistics: Statistics, chunk_size: int,
                 close_chunk: Callable[[], None]) -> None:
        self._statistics = statistics
        self._chunk_size = chunk_size
        self._close_chunk = close_chunk
        self._records = bytearray()
        # channel id -> [log time, offset, log time, offset, ...], in order of first message
        self._entries: Dict[int, List[int]] = {}
        self._channel_ids: Set[int] = set()

    def add_message(self, channel_id: int, log_time: int, data: Bytes, publish_time: int,
                    sequence: int) -> None:
        """Append one Message record; close the chunk once it exceeds the writer's chunk size.

        Nothing changes if the values do not fit their fields (``struct.error``), ``data`` is
        not bytes-like (``TypeError``) or the channel is not registered (``ValueError``).
        """
        record = _pack_message_head(_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence,
                                    log_time, publish_time) + data
        entries = self._entries.get(channel_id)
        if entries is None:
            entries = self._open_index(channel_id)
        records = self._records
        entries += (log_time, len(records))
        records += record
        if len(records) > self._chunk_size:
            self._close_chunk()

    def _open_index(self, channel_id: int) -> List[int]:
        if channel_id not in self._channel_ids:
            raise ValueError(f'channel {channel_id} is not registered')
        entries: List[int] = []
        self._entries[channel_id] = entries
        return entries

    # What mcap's Writer uses of a ChunkBuilder (module docstring).

    def add_schema(self, schema: Schema) -> None:
        self._records += _encode(schema)

    def add_channel(self, channel: Channel) -> None:
        self._records += _encode(channel)
        self._channel_ids.add(channel.id)

    @property
    def count(self) -> int:
        """Bytes of records in the open chunk (uncompressed)."""
        return len(self._records)

    @property
    def num_messages(self) -> int:
        return sum(len(entries) for entries in self._entries.values()) // 2

    @property
    def message_start_time(self) -> int:
        """Earliest log time in the open chunk; 0 if it holds no message."""
        return min((min(entries[::2]) for entries in self._entries.values()), default=0)

    @property
    def message_end_time(self) -> int:
        """Latest log time in the open chunk; 0 if it holds no message."""
        return max((max(entries[::2]) for entries in self._entries.values()), default=0)

    @property
    def message_indices(self) -> Dict[int, _EncodedRecord]:
        """The chunk's Message Index records, by channel in order of first message."""
        return {channel_id: _EncodedRecord(
                    _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX,
                                     _INDEX_FIXED + len(entries) * _INDEX_ENTRY_SIZE // 2,
                                     channel_id, len(entries) * _INDEX_ENTRY_SIZE // 2)
                    + struct.pack(f'<{len(entries)}Q', *entries))
                for channel_id, entries in self._entries.items()}

    def seal(self) -> 'ChunkBuffer':
        """Move the open chunk's records to a new buffer (for :func:`close_sealed`) and start an
        empty chunk here; channels stay registered."""
        sealed = ChunkBuffer(self._statistics, self._chunk_size, self._close_chunk)
        sealed._records, sealed._entries = self._records, self._entries
        sealed._channel_ids = self._channel_ids
        self._records, self._entries = bytearray(), {}
        return sealed

    def end(self) -> bytes:
        """The chunk's records; the writer is closing the chunk."""
        return bytes(self._records)

    def reset(self) -> None:
        """The writer has written the chunk and its indexes: count its messages in the
        statistics as ``Writer.add_message`` would have, one by one; start an empty chunk."""
        if self._entries:
            statistics = self._statistics
            start, end = self.message_start_time, self.message_end_time
            statistics.message_start_time = (
                start if statistics.message_count == 0
                else min(start, statistics.message_start_time))
            statistics.message_end_time = max(end, statistics.message_end_time)
            for channel_id, entries in self._entries.items():
                statistics.channel_message_counts[channel_id] += len(entries) // 2
            statistics.message_count += self.num_messages
        self._records.clear()
        self._entries.clear()


def install(writer: Writer, close_chunk: Optional[Callable[[], None]] = None) -> ChunkBuffer:
    """Put a :class:`ChunkBuffer` in place of ``writer``'s ChunkBuilder and return it.

    ``writer`` must be chunked and hold no schema, channel or message yet. ``close_chunk`` is
    called when a message fills the chunk (default: ``writer.flush``, which closes it at once).
    Raises :class:`McapWriterMismatch` if its private state is not what this module expects.
    """
    try:
        builder = writer._Writer__chunk_builder           # type: ignore[attr-defined]
        statistics = writer._Writer__statistics           # type: ignore[attr-defined]
        chunk_size = writer._Writer__chunk_size           # type: ignore[attr-defined]
    except AttributeError as error:
        raise McapWriterMismatch(f'mcap Writer has changed ({error}); fl_sim.bag.chunk_buffer '
                                 f'was verified with mcap {VERIFIED_MCAP_VERSION}') from error
    if type(builder) is not ChunkBuilder or not isinstance(statistics, Statistics):
        raise McapWriterMismatch(
            f'mcap Writer holds a {type(builder).__name__} and {type(statistics).__name__}, not '
            f'a ChunkBuilder and Statistics (unchunked writer, or mcap other than '
            f'{VERIFIED_MCAP_VERSION})')
    if builder.count:
        raise McapWriterMismatch('the writer already has schemas, channels or messages in its '
                                 'open chunk')
    # writer.flush closes the chunk as add_message's size check does, then flushes the stream
    buffer = ChunkBuffer(statistics, chunk_size, close_chunk or writer.flush)
    writer._Writer__chunk_builder = buffer                 # type: ignore[attr-defined]
    return buffer


def close_sealed(writer: Writer, sealed: ChunkBuffer, buffer: ChunkBuffer) -> None:
    """Have ``writer`` close the ``sealed`` chunk (compress, write, index it) as it closes its
    open one, then give it back its open ``buffer``. The caller keeps anything else from using
    the writer meanwhile."""
    writer._Writer__chunk_builder = sealed                 # type: ignore[attr-defined]
    try:
        writer.flush()
    finally:
        writer._Writer__chunk_builder = buffer             # type: ignore[attr-defined]
