"""Writing a rosbag2-compatible MCAP file (:class:`BagWriter`), readable up to the last closed
chunk if the process is killed. Messages go into the open chunk through :mod:`.chunk_buffer`
(about a microsecond each, inside the publishing node's thread); mcap's ``Writer`` does the
rest. Closing a chunk (compressing and writing a MiB) takes milliseconds; with ``background``
that happens in a thread of the writer's own (as rosbag2's recorder writes from a cache in a
thread of its own), whose compression and writes run beside the publishing thread, which only
seals the full chunk and goes on."""

import os
import queue
import struct
import threading
from pathlib import Path
from typing import Callable, Dict, Mapping, Optional, Sequence, Set, Tuple

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from fl_learning.cdr import leading_stamp_ns

from . import chunk_buffer
from .conventions import MESSAGE_ENCODING, PROFILE, PathLike
from .definitions import DefinitionNotFound, has_leading_stamp, message_definition
from .qos import OfferedQos, qos_profiles_to_yaml

LIBRARY = f'fl_sim.bag/0.1.0 {LIBRARY_IDENTIFIER}'
COMPRESSIONS = {'none': CompressionType.NONE, 'lz4': CompressionType.LZ4,
                'zstd': CompressionType.ZSTD}

# Encapsulation header and leading builtin_interfaces/Time of a little-endian CDR message; the
# encapsulation id 0x0001 is big endian, so read little endian it is 0x0100.
_CDR_LE_STAMP = struct.Struct('<H2xiI')
_CDR_LE = 0x0100


def _leading_stamp_ns(data: bytes) -> Optional[int]:
    """:func:`leading_stamp_ns`, in one unpack for little-endian CDR (what the middleware
    writes on a little-endian machine), by the general function for anything else."""
    try:
        encapsulation, sec, nanosec = _CDR_LE_STAMP.unpack_from(data)
    except struct.error:   # shorter than a stamp
        return None
    if encapsulation == _CDR_LE and sec >= 0 and nanosec < 1_000_000_000:
        return sec * 1_000_000_000 + nanosec
    return leading_stamp_ns(data)


class _UnbufferedFile:
    """A file the mcap writer writes to directly: each write reaches the operating system at
    once, so a killed process loses only what the writer holds in memory (the open chunk)."""

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._position = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view):]
        self._position += len(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        pass

    def close(self) -> None:
        os.close(self._fd)


class BagWriter:
    """Writes a rosbag2-compatible MCAP file. Never overwrites: the path must not exist.

    ``chunk_size`` [bytes, uncompressed] closes a chunk once exceeded; ``compression`` is one of
    ``none``, ``lz4``, ``zstd``. ``definition`` maps a type name to ``(encoding, text)``
    (default :func:`message_definition`). ``background``: full chunks are closed by a thread of
    the writer (module docstring; the file is the same byte for byte). After a failure there (a
    full disk) the file ends with the last chunk written, and every sealing, flush and close
    raises it. Messages are written from one thread at a time.
    """

    def __init__(self, path: PathLike, chunk_size: int = 1 << 20, compression: str = 'zstd',
                 library: str = LIBRARY,
                 definition: Callable[[str], Tuple[str, str]] = message_definition,
                 background: bool = False) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression {compression!r} is not one of {sorted(COMPRESSIONS)}')
        if chunk_size <= 0:
            raise ValueError(f'chunk_size must be positive, got {chunk_size}')
        self.path = Path(path)
        self._file = _UnbufferedFile(self.path)
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=COMPRESSIONS[compression])
        self._lock = threading.Lock()        # the writer: the closing thread, or the caller
        self._closer: Optional[_ChunkCloser] = None
        self._buffer = chunk_buffer.install(self._writer,
                                            self.close_chunk if background else None)
        if background:
            self._closer = _ChunkCloser(self._writer, self._buffer, self._lock)
        self._add_message = self._buffer.add_message
        self._writer.start(profile=PROFILE, library=library)
        self._definition = definition
        self._schemas: Dict[str, Tuple[int, bool]] = {}  # type -> (schema id, stamped)
        self._topics: Dict[str, int] = {}  # topic -> channel id
        self._stamped: Set[int] = set()    # channel ids whose type starts with a stamp
        self._closed = False

    def add_topic(self, topic: str, type_name: str, offered_qos: Sequence[OfferedQos] = (),
                  type_hash: str = '') -> int:
        """Register a topic (and its type's schema, once per type); returns the channel id."""
        if topic in self._topics:
            raise ValueError(f'topic {topic} is already in the bag')
        with self._lock:
            return self._add_topic(topic, type_name, offered_qos, type_hash)

    def _add_topic(self, topic: str, type_name: str, offered_qos: Sequence[OfferedQos],
                   type_hash: str) -> int:
        if type_name not in self._schemas:
            try:
                encoding, text = self._definition(type_name)
            except DefinitionNotFound:
                encoding, text = '', ''  # no definition installed: type name only
            schema_id = self._writer.register_schema(type_name, encoding, text.encode('utf-8'))
            self._schemas[type_name] = (schema_id, has_leading_stamp(type_name, text))
        schema_id, stamped = self._schemas[type_name]
        channel_id = self._writer.register_channel(
            topic, MESSAGE_ENCODING, schema_id,
            {'offered_qos_profiles': qos_profiles_to_yaml(offered_qos),
             'topic_type_hash': type_hash})
        self._topics[topic] = channel_id
        if stamped:
            self._stamped.add(channel_id)
        return channel_id

    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """Append one CDR message to the open chunk. ``publish_time_ns`` None: the message's
        leading stamp where its type has one (see :func:`has_leading_stamp`), else
        ``log_time_ns``. Raises ValueError for a channel not in the bag; a message that does not
        fit its fields (``struct.error``, ``TypeError``) is not written and leaves the bag intact.
        """
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
            if channel_id in self._stamped:
                stamp = _leading_stamp_ns(data)
                if stamp is not None:
                    publish_time_ns = stamp
        self._add_message(channel_id, log_time_ns, data, publish_time_ns, sequence)

    def close_chunk(self) -> None:
        """Close the open chunk: at once, or (``background``) seal it for the closing thread."""
        if self._closer is None:
            self._writer.flush()
        elif self._buffer.num_messages:
            self._closer.submit(self._buffer.seal())

    def flush(self) -> None:
        """Close the open chunk and hand everything to the operating system."""
        self._drain()
        with self._lock:
            self._writer.flush()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._drain()
        with self._lock:
            self._writer.add_metadata(name, dict(data))

    def close(self) -> None:
        """Write the last chunk, the summary and the footer; idempotent."""
        if not self._closed:
            self._closed = True
            try:
                self._drain()
                self._writer.finish()
            finally:
                if self._closer is not None:
                    self._closer.stop()
                self._file.close()

    def _drain(self) -> None:
        """Wait for the chunks sealed so far to be written; raise the closing thread's error."""
        if self._closer is not None:
            self._closer.wait()

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


class _ChunkCloser:
    """The thread that has the writer close sealed chunks, one after the other, in order."""

    def __init__(self, writer: Writer, buffer: chunk_buffer.ChunkBuffer,
                 lock: threading.Lock) -> None:
        self._writer, self._buffer, self._lock = writer, buffer, lock
        self._sealed: queue.Queue = queue.Queue()
        self._failure: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._run, name='bag-chunks', daemon=True)
        self._thread.start()

    def submit(self, sealed: chunk_buffer.ChunkBuffer) -> None:
        self._raise_failure()
        self._sealed.put(sealed)

    def wait(self) -> None:
        self._sealed.join()
        self._raise_failure()

    def stop(self) -> None:
        self._sealed.put(None)
        self._thread.join()

    def _raise_failure(self) -> None:
        """After a chunk failed to be written, nothing more is: every call says so."""
        if self._failure is not None:
            raise OSError(f'the bag could not be written: {self._failure}') from self._failure

    def _run(self) -> None:
        _leave_real_time_policy()
        while True:
            sealed = self._sealed.get()
            try:
                if sealed is None:
                    return
                if self._failure is None:   # after a failure the file ends at the last good chunk
                    with self._lock:
                        chunk_buffer.close_sealed(self._writer, sealed, self._buffer)
            except Exception as error:
                self._failure = error
            finally:
                self._sealed.task_done()


def _leave_real_time_policy() -> None:
    """Put the calling thread at the default policy (Linux: pid 0 is the calling thread). A
    thread inherits its creator's policy: in a real-time loop process the chunk closer would
    otherwise compress at a SCHED_FIFO priority above the MPC's. Lowering needs no privilege."""
    if hasattr(os, 'sched_getscheduler') and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
