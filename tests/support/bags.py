"""Reading the graph tests' bags: messages per topic (batches unpacked) and stamps."""

from pathlib import Path

from fl_sim.bag import read_topics
from fl_sim.recorded_run import BATCHES


def messages(bag: Path, *topics: str) -> dict:
    """Each topic's messages; of a batch topic, the elements of its batches, in order."""
    return {topic: [element for _, _, msg in rows
                    for element in (getattr(msg, BATCHES[topic]) if topic in BATCHES else [msg])]
            for topic, rows in read_topics(bag, topics).items()}


def stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
