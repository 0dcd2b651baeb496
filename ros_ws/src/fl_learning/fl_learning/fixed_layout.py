"""Fast CDR encoding and decoding of messages whose shape is fixed for a run.

In the 1 kHz loop the same message types cross between processes with the same joint names and
array lengths every step; only numbers change. Converting them to and from Python objects
(rosidl's generated classes) costs tens of µs per message and dominates the loop's CPU time
(``./scripts/bench graph``). A :class:`FixedLayout` instead keeps the serialized bytes of a
template message and where each field lies in them (fl_learning.cdr.layout):

* :meth:`FixedLayout.encode` copies the template and writes the new numbers into their spans;
* :meth:`FixedLayout.decode` checks that every other field's bytes (lengths, names, strings,
  fixed scalars) and the encapsulation equal the template's and reads the numbers out; a message
  of any other shape (another robot, a bad publisher) makes it return None, and
  :meth:`FixedLayout.read` then falls back to rclpy's deserialisation, so such a message is still
  read — and then validated — like any other.

Padding bytes between fields are never compared (rmw leaves their content unspecified) and are\nzero in what :meth:`FixedLayout.encode` writes.
Patchable field kinds: ``sequence<double>`` (with the template's length), ``double``, ``uint64``,
``uint32``, ``int32``, ``boolean`` and ``builtin_interfaces/Time`` (integer nanoseconds), named by
dotted paths such as ``header.stamp``.
"""

import struct
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from fl_learning.cdr import ENCAPSULATION_SIZE, Span, layout

_SCALARS = {'double': struct.Struct('<d'), 'uint64': struct.Struct('<Q'),
            'uint32': struct.Struct('<I'), 'int32': struct.Struct('<i'),
            'uint8': struct.Struct('<B'), 'boolean': struct.Struct('<?')}
_TIME = struct.Struct('<iI')
#: Most elements of a batch read on the fast path (a larger one is deserialized by rclpy).
MAX_BATCH = 1000
_NS = 1_000_000_000


class FixedLayout:
    """Encode/decode one message type with the shape of ``template`` (module docstring).

    :param template: a message with the run's fixed parts (names, array lengths, strings);
        the ``fields`` are overwritten per message, everything else is fixed.
    :param fields: dotted paths of the numeric fields that change per message.
    :raises ValueError: for an unknown path or a field kind this codec cannot patch.
    """

    def __init__(self, template, fields: Sequence[str]) -> None:
        self.message_type = type(template)
        serialized = serialize_message(template)
        spans, size = layout(template)
        if size != len(serialized):
            raise ValueError(f'layout of {self.message_type.__name__} ({size} B) does not match '
                             f'its serialization ({len(serialized)} B)')
        self.template = _zero_padding(serialized, spans)
        by_path = {span.path: span for span in spans}
        self.fields: Dict[str, Tuple[str, int, int]] = {}   # path -> (kind, offset, count)
        patched = set()
        for path in fields:
            kind, offset, count, covered = _field(by_path, path)
            self.fields[path] = (kind, offset, count)
            patched |= covered
        # What decode compares: every byte outside the patched fields, padding included (it is
        # zero in what encode writes; a message with other padding takes the slow path).
        self._static = _complement([(s.offset, s.offset + s.size) for s in spans if s.path in patched],
                                   len(self.template))
        self._arrays = {path: struct.Struct(f'<{count}d') for path, (kind, _, count)
                        in self.fields.items() if kind == 'double[]'}

    def encode(self, **values) -> bytes:
        """Serialized message: the template with ``values`` written in (``header__stamp=`` for
        ``header.stamp``); arrays must have the template's length, times are integer ns."""
        return self.encode_paths({key.replace('__', '.'): value for key, value in values.items()})

    def encode_paths(self, values: Mapping[str, object]) -> bytes:
        """:meth:`encode` with the fields named by their dotted paths (``steps[2].effort``)."""
        data = bytearray(self.template)
        for key, value in values.items():
            kind, offset, count = self.fields[key]
            if kind == 'double[]':
                array = np.asarray(value, dtype='<f8')
                if array.shape != (count,):
                    raise ValueError(f'{key} needs {count} values, got shape {array.shape}')
                data[offset:offset + 8 * count] = array.tobytes()
            elif kind == 'time':
                _TIME.pack_into(data, offset, value // _NS, value % _NS)
            else:
                _SCALARS[kind].pack_into(data, offset, value)
        return bytes(data)

    def decode(self, data: bytes) -> Optional[Dict[str, object]]:
        """The patched fields of ``data`` if it has the template's layout, else None.

        Arrays come back as new float arrays, times as integer nanoseconds. Padding must be
        zero (as :meth:`encode` writes it), else the message takes the slow path; up to 3 bytes of
        trailing padding (the middleware rounds sizes up to a multiple of 4) are accepted.
        """
        if not 0 <= len(data) - len(self.template) <= 3:
            return None
        template = self.template
        for start, end in self._static:
            if data[start:end] != template[start:end]:
                return None
        values: Dict[str, object] = {}
        for path, (kind, offset, count) in self.fields.items():
            if kind == 'double[]':
                values[path] = np.array(self._arrays[path].unpack_from(data, offset))
            elif kind == 'time':
                sec, nanosec = _TIME.unpack_from(data, offset)
                values[path] = sec * _NS + nanosec
            else:
                values[path] = _SCALARS[kind].unpack_from(data, offset)[0]
        return values

    def read(self, data: bytes):
        """``(values, None)`` on the fast path, ``(None, message)`` deserialized by rclpy else."""
        values = self.decode(data)
        if values is not None:
            return values, None
        return None, deserialize_message(data, self.message_type)


def _complement(ranges: List[Tuple[int, int]], size: int) -> List[Tuple[int, int]]:
    """The byte ranges of [0, size) outside ``ranges``, in order."""
    gaps, start = [], 0
    for begin, end in sorted(ranges):
        if begin > start:
            gaps.append((start, begin))
        start = max(start, end)
    return gaps + ([(start, size)] if start < size else [])


def _zero_padding(serialized: bytes, spans: Sequence[Span]) -> bytes:
    """``serialized`` with every byte outside the encapsulation and the fields set to zero, so
    that encoded messages are the same bytes in every process (bags compare bit for bit)."""
    data = bytearray(len(serialized))
    data[:ENCAPSULATION_SIZE] = serialized[:ENCAPSULATION_SIZE]
    for span in spans:
        data[span.offset:span.offset + span.size] = serialized[span.offset:span.offset + span.size]
    return bytes(data)


def _field(by_path: Dict[str, Span], path: str):
    """(kind, offset, element count, span paths covered) of one patchable field."""
    if f'{path}.sec' in by_path and f'{path}.nanosec' in by_path:
        return 'time', by_path[f'{path}.sec'].offset, 1, {f'{path}.sec', f'{path}.nanosec'}
    span = by_path.get(path)
    if span is not None and span.kind == 'double[]':
        return 'double[]', span.offset, span.size // 8, {path, f'{path}#length'}
    if span is not None and span.kind in _SCALARS:
        return span.kind, span.offset, 1, {path}
    raise ValueError(f'{path}: not a patchable field (a non-empty double[], a scalar or a Time)')


class FixedBatchLayout:
    """:class:`FixedLayout` for a message holding a header and a sequence of one fixed-shape
    element (the loop's ``*Batch`` messages), for any number of elements.

    A layout per element count is made on first use (its template holds that many copies of
    ``element``). :meth:`read` reads the count from the bytes first; a message whose count,
    header or elements do not fit takes rclpy's deserialisation, as with :class:`FixedLayout`.

    :param message_type: the batch type, with fields ``header`` and ``sequence``.
    :param element: a template element (the run's names and array lengths).
    :param fields: dotted paths, within an element, of its numeric fields that change.
    """

    def __init__(self, message_type: type, sequence: str, element, fields: Sequence[str]) -> None:
        self.message_type = message_type
        self.sequence = sequence
        self.element = element
        self.element_fields = list(fields)
        self._layouts: Dict[int, FixedLayout] = {}
        spans, _ = layout(self._template(1))
        self._count_offset = next(s.offset for s in spans if s.path == f'{sequence}#length')
        self._sizes = [len(self._layout(count).template) for count in (1, 2)]

    def _template(self, count: int):
        return self.message_type(**{self.sequence: [self.element] * count})

    def _layout(self, count: int) -> FixedLayout:
        if count not in self._layouts:
            self._layouts[count] = FixedLayout(self._template(count), ['header.stamp'] + [
                f'{self.sequence}[{i}].{path}' for i in range(count) for path in self.element_fields])
        return self._layouts[count]

    def encode(self, stamp: int, elements: Sequence[Mapping[str, object]]) -> bytes:
        """The batch of ``elements`` (each: element path -> value), stamped ``stamp`` [ns]."""
        values: Dict[str, object] = {'header.stamp': stamp}
        for index, element in enumerate(elements):
            values.update({f'{self.sequence}[{index}].{path}': value
                           for path, value in element.items()})
        return self._layout(len(elements)).encode_paths(values)

    def decode(self, data: bytes) -> Optional[Tuple[int, List[Dict[str, object]]]]:
        """(header stamp [ns], per element: its patched fields) if ``data`` has the layout of a
        batch of this element, else None."""
        if len(data) < self._count_offset + 4 or data[:ENCAPSULATION_SIZE] != \
                self._layout(1).template[:ENCAPSULATION_SIZE]:
            return None
        count = struct.unpack_from('<I', data, self._count_offset)[0]
        one, two = self._sizes   # the size of a count, up to each element's alignment padding
        if count > MAX_BATCH or abs(len(data) - one - (count - 1) * (two - one)) > 8 * (count + 1):
            return None
        values = self._layout(count).decode(data)
        if values is None:
            return None
        elements = []
        for index in range(count):
            prefix = f'{self.sequence}[{index}].'
            elements.append({path: values[prefix + path] for path in self.element_fields})
        return values['header.stamp'], elements

    def read(self, data: bytes):
        """``((stamp, elements), None)`` on the fast path, ``(None, message)`` deserialized by
        rclpy else."""
        values = self.decode(data)
        if values is not None:
            return values, None
        return None, deserialize_message(data, self.message_type)
