"""What the recorder saw per topic: a metadata record written when a recording finishes."""

import json
from dataclasses import asdict, dataclass
from typing import Dict, Mapping

from .conventions import BagError

RECORDER_STATISTICS = 'fl_sim.recorder'   # name of the metadata record


@dataclass
class TopicStatistics:
    """What the recorder saw on one topic.

    ``sequence_gaps`` counts messages missing between consecutive publication sequence numbers of
    the topic's publisher (counted while the topic has exactly one publisher: then it includes
    every loss); ``message_lost`` is the middleware's message-lost event count (the only one with
    several publishers). The two overlap, so ``dropped`` is the larger.
    """

    received: int = 0
    sequence_gaps: int = 0
    message_lost: int = 0

    @property
    def dropped(self) -> int:
        return max(self.sequence_gaps, self.message_lost)


def statistics_metadata(topics: Mapping[str, TopicStatistics],
                        extra: Mapping[str, str] = {}) -> Dict[str, str]:
    """Key/value strings of the :data:`RECORDER_STATISTICS` metadata record."""
    return {**{key: str(value) for key, value in extra.items()},
            'topics': json.dumps({name: asdict(stats) for name, stats in sorted(topics.items())}),
            'dropped': str(sum(stats.dropped for stats in topics.values()))}


def parse_statistics_metadata(data: Mapping[str, str]) -> Dict[str, TopicStatistics]:
    """Per-topic statistics of a :data:`RECORDER_STATISTICS` record."""
    try:
        return {name: TopicStatistics(**values)
                for name, values in json.loads(data['topics']).items()}
    except (KeyError, TypeError, ValueError) as error:
        raise BagError(f'malformed {RECORDER_STATISTICS} metadata: {error}') from error
