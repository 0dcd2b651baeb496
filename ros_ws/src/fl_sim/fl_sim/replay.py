"""Republish a bag: the recorded CDR bytes, at the recorded pace scaled by a rate, with /clock.

Messages go out in log-time order, message i at ``t0 + (log_time_i - log_time_0) / rate`` of the
wall clock, each topic with the QoS its recorded publishers offered (the recorded profile with a
KEEP_LAST ``queue_depth`` history, like ``ros2 bag play``). /clock (rosgraph_msgs/msg/Clock): the
recorded /clock messages if the bag has them, else a Clock of each message's publish time (its
header stamp) published before it, for topics whose type starts with a header; that clock is
reliable, so best-effort (ClockQoS) and reliable subscribers both receive it.
"""

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from fl_learning import stop_request
from fl_sim.bag import (BagInfo, OfferedQos, has_leading_stamp, iter_messages,
                        message_class, read_info)

CLOCK_TOPIC = '/clock'
SLEEP_SLICE_S = 0.1   # longest sleep between checks for a stop request
EARLY_S = 2e-4        # a message due this soon goes out at once (a shorter sleep costs more)
ACK_TIMEOUT_S = 5.0   # at the end, wait this long for subscribers to acknowledge


@dataclass(frozen=True)
class ReplayOptions:
    rate: float = 1.0                           # playback speed factor
    topics: Optional[Tuple[str, ...]] = None    # None: every topic of the bag
    clock: bool = True                          # publish /clock
    loop: bool = False                          # start over at the end (the clock jumps back)
    queue_depth: int = 1000                     # KEEP_LAST depth of every publisher
    wait_for_subscribers: float = 0.0           # [s] wait until each topic is matched; 0: don't

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f'rate must be a positive number, got {self.rate}')
        if self.queue_depth < 1:
            raise ValueError(f'queue_depth must be at least 1, got {self.queue_depth}')
        if not self.wait_for_subscribers >= 0:
            raise ValueError(f'wait_for_subscribers must be >= 0 s, got '
                             f'{self.wait_for_subscribers}')


def _compatibility(offer: OfferedQos) -> tuple:
    return (offer.reliability, offer.durability, offer.deadline_ns, offer.liveliness,
            offer.liveliness_lease_duration_ns)


def publisher_qos(offers: Sequence[OfferedQos], depth: int) -> QoSProfile:
    """The recorded publishers' profile if they agree on every policy that decides
    compatibility (rosbag2's rule), else reliable volatile; KEEP_LAST ``depth`` history."""
    profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth)
    if offers and len({_compatibility(offer) for offer in offers}) == 1:
        offer = offers[0]
        if (offer.reliability not in ('reliable', 'best_effort')
                or offer.durability not in ('volatile', 'transient_local')):
            return profile
        profile.reliability = ReliabilityPolicy.get_from_short_key(offer.reliability)
        profile.durability = DurabilityPolicy.get_from_short_key(offer.durability)
        profile.liveliness = LivelinessPolicy.get_from_short_key(offer.liveliness)
        profile.deadline = Duration(nanoseconds=offer.deadline_ns)
        profile.lifespan = Duration(nanoseconds=offer.lifespan_ns)
        profile.liveliness_lease_duration = Duration(
            nanoseconds=offer.liveliness_lease_duration_ns)
    return profile


class Replayer:
    """Publishers for the selected topics of a bag, and the paced playback."""

    def __init__(self, node: Node, info: BagInfo, options: ReplayOptions) -> None:
        self.node, self.info, self.options = node, info, options
        wanted = set(options.topics) if options.topics is not None else set(info.topics)
        unknown = wanted - set(info.topics)
        if unknown:
            raise ValueError(f'no topic {", ".join(sorted(unknown))} in {info.path}; it has '
                             f'{", ".join(sorted(info.topics))}')
        recorded_clock = CLOCK_TOPIC in info.topics
        if options.clock and recorded_clock:
            wanted.add(CLOCK_TOPIC)
        else:
            wanted.discard(CLOCK_TOPIC)
        self.topics = sorted(wanted)
        self.publishers = {
            topic: node.create_publisher(
                message_class(info.topics[topic].type_name), topic,
                publisher_qos(info.topics[topic].offered_qos, options.queue_depth))
            for topic in self.topics}
        # Without a recorded /clock, the clock follows the stamps of stamped topics.
        self.stamped = set()
        self.clock_publisher = None
        if options.clock and not recorded_clock:
            self.stamped = {topic for topic in self.topics
                            if has_leading_stamp(info.topics[topic].type_name,
                                                 info.topics[topic].definition)}
            self.clock_publisher = node.create_publisher(
                Clock, CLOCK_TOPIC, QoSProfile(depth=options.queue_depth))
        self.published: Dict[str, int] = {topic: 0 for topic in self.topics}
        self.clocks_published = 0

    def all_publishers(self) -> List:
        return [*self.publishers.values(), *([self.clock_publisher] if self.clock_publisher
                                             else [])]

    def unmatched(self, timeout: float) -> List[str]:
        """Wait up to ``timeout`` for a subscriber on every topic; the topics still without."""
        deadline = time.monotonic() + timeout
        while True:
            missing = [publisher.topic_name for publisher in self.all_publishers()
                       if publisher.get_subscription_count() == 0]
            if not missing or time.monotonic() >= deadline:
                return missing
            time.sleep(0.01)

    def play(self) -> bool:
        """One pass over the bag; False if stopped by a signal."""
        origin_log = None
        origin_wall = time.monotonic_ns()
        last_clock = None
        for message in iter_messages(self.info.path, self.topics, info=self.info):
            if origin_log is None:
                origin_log = message.log_time
            due = origin_wall + (message.log_time - origin_log) / self.options.rate
            if not _sleep_until(due):
                return False
            if message.topic in self.stamped and (last_clock is None
                                                  or message.publish_time > last_clock):
                last_clock = message.publish_time
                self._publish_clock(last_clock)
            self.publishers[message.topic].publish(message.data)
            self.published[message.topic] += 1
        return True

    def _publish_clock(self, time_ns: int) -> None:
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(time_ns, 1_000_000_000)
        self.clock_publisher.publish(clock)
        self.clocks_published += 1


def _sleep_until(due_ns: float) -> bool:
    while not stop_request.requested():
        remaining = (due_ns - time.monotonic_ns()) * 1e-9
        if remaining <= EARLY_S:
            return True
        time.sleep(min(remaining, SLEEP_SLICE_S))
    return False


def run(bag: Path, options: ReplayOptions) -> int:
    """Replay ``bag``; exit status 0 (done or stopped by a signal), 3 if subscribers never came."""
    info = read_info(bag)
    if info.truncation:
        print(f'replay: {bag} is truncated ({info.truncation}); replaying its '
              f'{info.message_count} readable messages', flush=True)
    stop_request.install()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bag_replay')
    try:
        replayer = Replayer(node, info, options)
        if options.wait_for_subscribers > 0:
            missing = replayer.unmatched(options.wait_for_subscribers)
            if missing:
                print(f'replay: no subscriber after {options.wait_for_subscribers} s on '
                      f'{", ".join(missing)}', flush=True)
                return 3
        started = time.monotonic()
        while replayer.play() and options.loop:
            pass
        duration = time.monotonic() - started
        for publisher in replayer.all_publishers():
            if not publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
                print(f'replay: {publisher.topic_name}: not every message was acknowledged',
                      flush=True)
        total = sum(replayer.published.values())
        clock = (f', {replayer.clocks_published} /clock from stamps'
                 if replayer.clock_publisher else '')
        print(f'replay: published {total} messages on {len(replayer.topics)} topics in '
              f'{duration:.2f} s (rate {options.rate}){clock}', flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
