"""rosbag2-compatible MCAP bags: writing, reading (also of bags cut short by SIGKILL), no rclpy.

A bag written here is what ``ros2 bag record -s mcap`` (Jazzy) writes for the same topics:

- header profile ``ros2``; one schema per message type, named ``pkg/msg/Type``, encoding
  ``ros2msg``, data = the complete definition as rosbag2 assembles it (:mod:`.definitions`);
- one channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (the
  publishers' QoS, YAML as rosbag2 serialises it, :mod:`.qos`) and ``topic_type_hash``
  (``RIHS01_…``);
- messages: ``log_time`` = wall-clock receive time [ns since the Unix epoch], ``publish_time`` =
  the message's header stamp where the type starts with a ``std_msgs/Header`` (the ``clock`` field
  of ``rosgraph_msgs/msg/Clock``), else ``log_time`` (:func:`fl_learning.cdr.leading_stamp_ns`),
  read from the CDR bytes, never deserialised;
- chunked; every chunk reaches the operating system as soon as it is closed, so a process killed
  mid-recording leaves all closed chunks readable (:func:`read_info` reports the truncation);
- when the recorder finishes, a metadata record of what it saw per topic (:mod:`.recorder_statistics`).

Reading (:mod:`.reader`): :func:`read_info` (topics, counts, times, truncation, recorder
statistics), :func:`iter_messages` (raw CDR bytes in log-time order), :func:`read_topics` (per
topic, the list of ``(log_time_ns, publish_time_ns, message)``). The reader walks the file record
by record, so it needs no summary section: a finished bag and one cut at any byte read the same
way, up to the last complete chunk.

Decoding to ROS message objects is the only part that needs ROS: :func:`rclpy_decoder` imports
``rclpy.serialization`` when called, and every reading function takes another decoder instead
(e.g. one built on ``mcap_ros2``), so this package imports and reads raw bags without rclpy.
Writing is :class:`BagWriter` (:mod:`.writer`); :mod:`.conventions` holds the profile, the
encodings and :class:`BagError`. This package exports the public names of its modules.
"""

from .conventions import (MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING_IDL, SCHEMA_ENCODING_MSG,
                          BagError, PathLike)
from .definitions import (DEFINITION_SEPARATOR, DefinitionNotFound, definition_delimiter,
                          first_field_type, has_leading_stamp, message_definition, split_type_name)
from .qos import DURATION_INFINITE_NS, OfferedQos, qos_profiles_from_yaml, qos_profiles_to_yaml
from .reader import (BagInfo, Decoder, RawMessage, TimedMessage, TopicInfo, iter_messages,
                     message_class, rclpy_decoder, read_info, read_topics)
from .recorder_statistics import (RECORDER_STATISTICS, TopicStatistics, parse_statistics_metadata,
                                  statistics_metadata)
from .writer import COMPRESSIONS, LIBRARY, BagWriter

__all__ = [
    'BagError', 'BagInfo', 'BagWriter', 'COMPRESSIONS', 'DEFINITION_SEPARATOR',
    'DURATION_INFINITE_NS', 'Decoder', 'DefinitionNotFound', 'LIBRARY', 'MESSAGE_ENCODING',
    'OfferedQos', 'PROFILE', 'PathLike', 'RECORDER_STATISTICS', 'RawMessage',
    'SCHEMA_ENCODING_IDL', 'SCHEMA_ENCODING_MSG', 'TimedMessage', 'TopicInfo', 'TopicStatistics',
    'definition_delimiter', 'first_field_type', 'has_leading_stamp', 'iter_messages',
    'message_class', 'message_definition', 'parse_statistics_metadata', 'qos_profiles_from_yaml',
    'qos_profiles_to_yaml', 'rclpy_decoder', 'read_info', 'read_topics', 'split_type_name',
    'statistics_metadata',
]
