"""MCAP recorder: every graph topic (or a chosen list) into one rosbag2-compatible bag.

Like ``ros2 bag record -a -s mcap``: topics are discovered periodically; each gets a raw
subscription (the recorder never deserialises) with the QoS its publishers offer (reliable and
transient-local where all of them are, so latched topics such as /robot_description arrive) and a
deep history (``queue_depth``) so bursts wait in the middleware instead of being dropped. The file
layout is :mod:`fl_sim.bag`.

A topic whose publishers are all in the recorder's own process (a container with the 1 kHz
loop's nodes) is recorded inside its publishers instead, as rosbag2 records high-rate topics
(fl_learning.intra_process): each publish hands its bytes to the recorder directly, with no
reader, no delivery and no callback. Should a publisher in another process appear on such a topic, the
topic is recorded through a subscription from then on (a few messages around the switch may be
recorded twice; the log says so).

Drops are counted per topic from the publishers' sequence numbers (a gap between consecutive
numbers is a lost message; counted while a topic has one publisher) and from the middleware's
message-lost event, logged at the end and stored in the bag's ``fl_sim.recorder`` metadata record.

On SIGINT/SIGTERM the recorder stops discovering, takes what the middleware still holds (until
``drain_timeout`` or a second signal), then writes the statistics, the summary and the footer.
After SIGKILL every chunk closed so far is readable (chunks close at ``chunk_size`` bytes or every
``flush_period`` seconds). A full chunk is compressed and written by the bag writer's own thread
(fl_sim.bag.writer, ``background``): the thread that records, the 1 kHz loop's where the recorder
taps its publishers, only seals it.

    ros_ws/install/fl_sim/lib/fl_sim/recorder --ros-args -p output:=run.mcap
"""

import inspect
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import rclpy
from fl_learning import intra_process, stop_request
from fl_learning.event_loop import drain
from fl_learning.node_runtime import ConfigurationError
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterUninitializedException)
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.task import Future
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from fl_sim.bag import (COMPRESSIONS, RECORDER_STATISTICS, BagWriter, BagError, OfferedQos,
                        TopicStatistics, message_class, statistics_metadata)

# Recorded only when listed in `topics`.
ROS_INTERNAL_TOPICS = frozenset({'/rosout', '/parameter_events'})
EXECUTORS: Dict[str, Callable[[], Executor]] = {'events': EventsExecutor,
                                                'single': SingleThreadedExecutor}
SPIN_SLICE_S = 0.1   # longest wait between checks for a stop request


@dataclass(frozen=True)
class RecorderConfig:
    output: Path
    topics: Tuple[str, ...]        # empty: every topic discovered
    chunk_size: int                # [bytes, uncompressed]
    compression: str
    queue_depth: int               # KEEP_LAST depth of every subscription
    discovery_period: float        # [s]
    flush_period: float            # [s], 0: chunks close by size only
    drain_timeout: float           # [s]
    executor: str


def _integer(low: int, high: int, text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=True,
                               integer_range=[IntegerRange(from_value=low, to_value=high)])


def _real(low: float, high: float, text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=True,
                               floating_point_range=[FloatingPointRange(from_value=low,
                                                                        to_value=high)])


def _text(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=True)


PARAMETERS = {
    'output': ('', _text('bag file to create (never overwritten); default '
                         'fl_record_<date>_<time>.mcap in the working directory')),
    'topics': (Parameter.Type.STRING_ARRAY,
               _text('absolute topic names to record; empty: every topic except hidden ones, '
                     '/rosout and /parameter_events')),
    'chunk_size': (1 << 20, _integer(4096, 1 << 28, 'chunk size [bytes, uncompressed]')),
    'compression': ('zstd', _text(f'chunk compression: one of {sorted(COMPRESSIONS)}')),
    'queue_depth': (10000, _integer(1, 1_000_000, 'KEEP_LAST depth of each subscription')),
    'discovery_period': (0.2, _real(0.01, 60.0, 'period of topic discovery [s]')),
    'flush_period': (1.0, _real(0.0, 3600.0, 'close the open chunk at least this often [s]; '
                                             '0: by size only')),
    'drain_timeout': (1.0, _real(0.0, 60.0, 'after SIGINT/SIGTERM, take queued messages for at '
                                            'most this long [s] (alone; in a container, '
                                            'the container drains, 1 s)')),
    'executor': ('events', _text(f'rclpy executor: one of {sorted(EXECUTORS)}')),
}


def declare_config(node: Node) -> RecorderConfig:
    """Declare the parameters (read only, with ranges) and return the validated configuration."""
    try:
        for name, (default, descriptor) in PARAMETERS.items():
            node.declare_parameter(name, default, descriptor)
    except (InvalidParameterValueException, InvalidParameterTypeException) as error:
        raise ConfigurationError(str(error)) from error
    value = {name: node.get_parameter(name).value for name in PARAMETERS if name != 'topics'}
    try:
        topics = tuple(node.get_parameter('topics').value)
    except ParameterUninitializedException:  # `-p topics:=[]` or not given
        topics = ()
    relative = [topic for topic in topics if not topic.startswith('/')]
    if relative:
        raise ConfigurationError(f'topics must be absolute names (start with /): {relative}')
    for name, choices in (('compression', COMPRESSIONS), ('executor', EXECUTORS)):
        if value[name] not in choices:
            raise ConfigurationError(f'{name} {value[name]!r} is not one of {sorted(choices)}')
    output = Path(value['output'] or time.strftime('fl_record_%Y%m%d_%H%M%S.mcap'))
    if output.exists():
        raise ConfigurationError(f'output {output} exists; the recorder never overwrites a file')
    return RecorderConfig(output=output, topics=topics, chunk_size=value['chunk_size'],
                          compression=value['compression'], queue_depth=value['queue_depth'],
                          discovery_period=value['discovery_period'],
                          flush_period=value['flush_period'],
                          drain_timeout=value['drain_timeout'], executor=value['executor'])


def offered_qos(endpoint: TopicEndpointInfo) -> OfferedQos:
    """A publisher's QoS profile as the bag stores it."""
    qos = endpoint.qos_profile
    return OfferedQos(
        history=qos.history.short_key, depth=qos.depth, reliability=qos.reliability.short_key,
        durability=qos.durability.short_key, deadline_ns=qos.deadline.nanoseconds,
        lifespan_ns=qos.lifespan.nanoseconds, liveliness=qos.liveliness.short_key,
        liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def subscription_qos(offers: Sequence[OfferedQos], depth: int) -> Tuple[QoSProfile, List[str]]:
    """QoS that connects to every offer (rosbag2's rule) with a deep KEEP_LAST history.

    Reliable if every publisher is, transient local if every publisher is; returns the profile
    and warnings for mixed offers (some messages or latched samples may then be missed).
    """
    reliable = all(offer.reliability == 'reliable' for offer in offers)
    latched = all(offer.durability == 'transient_local' for offer in offers)
    warnings = []
    if not reliable and any(offer.reliability == 'reliable' for offer in offers):
        warnings.append('some publishers are reliable, some not: subscribing best effort')
    if not latched and any(offer.durability == 'transient_local' for offer in offers):
        warnings.append('some publishers are transient local, some not: latched samples of '
                        'the transient-local ones are not retrieved')
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    return profile, warnings


def _type_hash(endpoint: TopicEndpointInfo) -> str:
    text = str(endpoint.topic_type_hash)
    return '' if text == 'INVALID' else text


@dataclass
class _Recorded:
    """One recorded topic: its channel and counters."""

    channel_id: int
    stats: TopicStatistics
    message_type: type
    qos: QoSProfile
    single_publisher: bool = True
    last_sequence: Optional[int] = None
    subscription: Optional[Subscription] = None
    tapped: List[Tuple[intra_process.LocalPublisher, intra_process.Tap]] = field(
        default_factory=list)


# rclpy passes message info to callbacks whose signature takes two arguments.
_MESSAGE_AND_INFO = inspect.Signature([
    inspect.Parameter('message', inspect.Parameter.POSITIONAL_ONLY),
    inspect.Parameter('info', inspect.Parameter.POSITIONAL_ONLY)])


class RecorderNode(Node):
    """Discovers topics, subscribes raw with adapted QoS, writes every message to the bag."""

    def __init__(self, **node_options) -> None:
        """``node_options`` go to rclpy's Node (e.g. ``context``, ``parameter_overrides``)."""
        super().__init__('recorder', **node_options)
        self.config = declare_config(self)
        self.config.output.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.bag = BagWriter(self.config.output, chunk_size=self.config.chunk_size,
                                 compression=self.config.compression, background=True)
        except OSError as error:
            raise ConfigurationError(f'cannot create {self.config.output}: {error}') from error
        self.recorded: Dict[str, _Recorded] = {}
        self._ignored: set = set()
        self.started_ns = time.time_ns()
        self.get_logger().info(
            f'writing {self.config.output} (chunks of {self.config.chunk_size} B, '
            f'{self.config.compression}, queue depth {self.config.queue_depth}, '
            f'{self.config.executor} executor); topics: '
            f'{", ".join(self.config.topics) if self.config.topics else "all"}')
        self._finished = False
        self._discovery = self.create_timer(self.config.discovery_period, self.discover)
        if self.config.flush_period > 0:
            self.create_timer(self.config.flush_period, self.bag.close_chunk)
        self.discover()

    @property
    def received(self) -> int:
        return sum(recorded.stats.received for recorded in self.recorded.values())

    def _wanted(self, topic: str) -> bool:
        if self.config.topics:
            return topic in self.config.topics
        return topic not in ROS_INTERNAL_TOPICS and not topic_or_service_is_hidden(topic)

    def discover(self) -> None:
        """Subscribe to wanted topics that have publishers; refresh the single-publisher flags."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.recorded or topic in self._ignored or not self._wanted(topic):
                continue
            if len(types) != 1:
                self._ignore(topic, f'it carries several types {types}')
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:
                self._record(topic, types[0], publishers)
        for topic, recorded in self.recorded.items():
            count = self.count_publishers(topic)
            recorded.single_publisher = count == 1
            if recorded.tapped and count > len(recorded.tapped):
                self._subscribe_instead(topic, recorded)

    def stop_discovery(self) -> None:
        self.destroy_timer(self._discovery)

    def _ignore(self, topic: str, reason: str) -> None:
        self._ignored.add(topic)
        self.get_logger().warning(f'not recording {topic}: {reason}')

    def _record(self, topic: str, type_name: str, publishers: List[TopicEndpointInfo]) -> None:
        try:
            message_type = message_class(type_name)
        except BagError as error:
            self._ignore(topic, str(error))
            return
        offers = [offered_qos(endpoint) for endpoint in publishers]
        qos, warnings = subscription_qos(offers, self.config.queue_depth)
        for warning in warnings:
            self.get_logger().warning(f'{topic}: {warning}')
        channel_id = self.bag.add_topic(topic, type_name, offers, _type_hash(publishers[0]))
        recorded = _Recorded(channel_id, TopicStatistics(), message_type, qos)
        self.recorded[topic] = recorded
        local = intra_process.local_publishers(topic)
        if len(local) == len(publishers):
            for publisher in local:
                tap = self._tap(recorded)
                publisher.add_tap(tap)
                recorded.tapped.append((publisher, tap))
            self.get_logger().info(f'recording {topic} [{type_name}] inside its '
                                   f'{len(local)} publisher(s) in this process')
            return
        self._subscribe(topic, recorded)
        self.get_logger().info(
            f'recording {topic} [{type_name}] {qos.reliability.short_key}, '
            f'{qos.durability.short_key}, {len(publishers)} publisher(s)')

    def _subscribe(self, topic: str, recorded: _Recorded) -> None:
        events = SubscriptionEventCallbacks(message_lost=lambda event: self._lost(recorded, event))
        recorded.subscription = self.create_subscription(
            recorded.message_type, topic, self._message_callback(recorded), recorded.qos,
            raw=True, event_callbacks=events)

    def _subscribe_instead(self, topic: str, recorded: _Recorded) -> None:
        """A tapped topic has a publisher in another process: a subscription takes over."""
        self._subscribe(topic, recorded)
        for publisher, tap in recorded.tapped:
            publisher.remove_tap(tap)
        recorded.tapped = []
        self.get_logger().warning(f'{topic} has a publisher in another process: recorded through '
                                  'a subscription from now on (a few messages around the switch '
                                  'may be in the bag twice)')

    def _tap(self, recorded: _Recorded) -> intra_process.Tap:
        """Write each message a local publisher publishes (serialized if it is an object). It
        runs in the publisher's callback: a failure to write is logged, never raised there."""
        write, stats, channel_id = self.bag.write, recorded.stats, recorded.channel_id

        def on_publish(message) -> None:
            data = message if isinstance(message, bytes) else serialize_message(message)
            stats.received += 1
            try:
                write(channel_id, time.time_ns(), data, sequence=stats.received & 0xFFFFFFFF)
            except Exception as error:   # a full disk must not stop the publishing node
                stats.message_lost += 1
                if stats.message_lost == 1:
                    self.get_logger().error(f'cannot write to {self.config.output}: {error!r}')

        return on_publish

    @staticmethod
    def _lost(recorded: _Recorded, event) -> None:
        recorded.stats.message_lost += event.total_count_change

    def _message_callback(self, recorded: _Recorded) -> Callable:
        write, count_from_middleware = self.bag.write, intra_process.count_from_middleware
        stats = recorded.stats
        channel_id = recorded.channel_id

        def on_message(data, info=None) -> None:
            count_from_middleware()
            if info is None:  # rclpy 7.1's EventsExecutor passes (message, info) as one tuple
                data, info = data
            sequence = info['publication_sequence_number']
            if sequence is not None:
                last = recorded.last_sequence
                if last is not None and sequence > last + 1 and recorded.single_publisher:
                    stats.sequence_gaps += sequence - last - 1
                recorded.last_sequence = sequence
            stats.received += 1
            write(channel_id, info['received_timestamp'] or time.time_ns(), data,
                  sequence=(sequence or 0) & 0xFFFFFFFF)

        on_message.__signature__ = _MESSAGE_AND_INFO
        return on_message

    def finish(self) -> None:
        """Write the statistics record and close the bag (summary, footer); log the totals.
        Runs once; also when the node is destroyed inside a container."""
        if self._finished:
            return
        self._finished = True
        for recorded in self.recorded.values():
            for publisher, tap in recorded.tapped:
                publisher.remove_tap(tap)
            recorded.tapped = []
        late = self.take_remaining() if self.context.ok() else 0
        stats = {topic: recorded.stats for topic, recorded in self.recorded.items()}
        self.bag.add_metadata(RECORDER_STATISTICS, statistics_metadata(stats, {
            'started_ns': self.started_ns, 'stopped_ns': time.time_ns(),
            'executor': self.config.executor, 'queue_depth': self.config.queue_depth}))
        self.bag.close()
        dropped = {topic: s.dropped for topic, s in stats.items() if s.dropped}
        self.get_logger().info(f'wrote {self.received} messages on {len(stats)} topics to '
                               f'{self.config.output} ({late} taken after the executor went '
                               f'quiet); dropped {sum(dropped.values())}')
        if dropped:
            self.get_logger().warning(f'dropped messages per topic: {dropped}')
        never = sorted(set(self.config.topics) - set(stats))
        if never:
            self.get_logger().warning(f'requested topics never published: {never}')

    def take_remaining(self) -> int:
        """Write what the subscriptions still hold, taken directly, past the executor; the count.

        Draining ends on a quiet slice, which the executor's events decide; this take leaves
        nothing that the middleware had delivered when the file closes.
        """
        taken = 0
        for recorded in self.recorded.values():
            subscription = recorded.subscription
            if subscription is None:   # recorded inside its publishers
                continue
            on_message = subscription.callback
            with subscription.handle:
                while (message := subscription.handle.take_message(subscription.msg_type,
                                                                   True)) is not None:
                    on_message(*message)
                    taken += 1
        return taken

    def destroy_node(self) -> None:
        self.finish()
        super().destroy_node()


def _spin_slice(executor: Executor, seconds: float) -> None:
    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


def main(args=None) -> None:
    """Record until SIGINT/SIGTERM; exit 0, or 2 when the configuration is refused."""
    stop_request.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    status = 0
    try:
        node = RecorderNode()
        executor = EXECUTORS[node.config.executor]()
        executor.add_node(node)
        while not stop_request.requested():
            _spin_slice(executor, SPIN_SLICE_S)
        node.stop_discovery()
        drain(lambda seconds: _spin_slice(executor, seconds), node.config.drain_timeout,
              lambda: node.received)
    except ConfigurationError as error:
        rclpy.logging.get_logger('recorder').fatal(f'configuration refused: {error}')
        status = 2
    finally:
        if node is not None:
            node.finish()
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(status)
