"""Model versions on the wire without resending the kernel points they share.

A MismatchModel's terms (fl_msgs/KernelExpansion) carry points Z (m × d) and weights α (n × m).
Between two versions the sparse GP's weights change with every sample it absorbs; its points
change only when a sample is novel enough to join them (replacing the least useful one once the
GP is full), and its hyperparameters only at fits. On the paper's task (20 s in process, 2001
versions) 78 % of the versions had the previous version's points, which are 80 % of a version's
bytes (67 of 86 kB at M = 300, d = 28); a residual model's frozen base never changes them.

So the sender (:class:`PointsSender`, the learner) sends a term's points only when they differ
from those it last sent for that term, and at least every :data:`KEYFRAME_VERSIONS` versions;
otherwise the term goes out without points and its ``points_version`` names the version that sent
them. ``points_version`` equal to the message's version means "the points are here" (also for a
term with none). The receiver (:class:`PointsReceiver`, a controller) keeps, per term, the last
points sent in full and resolves a reference to them; a reference to points it never got (a
version dropped by a newest-only subscription, a reader that joined late) is refused, and the
next full version, at most :data:`KEYFRAME_VERSIONS` later, resolves again. A transient-local
history as deep as that (fl_learning.qos ``MODEL``) holds a full version for every late joiner.
Bag readers resolve the same way, reading the topic in order.
"""

from typing import Dict, List, Optional, Tuple

import numpy as np

#: A term's points are sent in full at least every this many versions (the learner's
#: transient-local history, qos.MODEL, keeps as many).
KEYFRAME_VERSIONS = 10


class PointsSender:
    """Which terms of each version go out with their points (module docstring)."""

    def __init__(self, keyframe_versions: int = KEYFRAME_VERSIONS) -> None:
        if keyframe_versions < 1:
            raise ValueError(f'keyframe_versions must be >= 1, got {keyframe_versions}')
        self.keyframe_versions = keyframe_versions
        self._sent: Dict[int, Tuple[int, np.ndarray]] = {}   # term -> (version, points)

    def points_versions(self, version: int, points: List[np.ndarray]) -> List[int]:
        """For each term's ``points`` of ``version``: ``version`` to send them, or the earlier
        version that sent the same points."""
        chosen = []
        for term, term_points in enumerate(points):
            sent = self._sent.get(term)
            if (sent is not None and 0 <= version - sent[0] < self.keyframe_versions
                    and (sent[1] is term_points or np.array_equal(sent[1], term_points))):
                chosen.append(sent[0])
            else:
                self._sent[term] = (version, term_points)
                chosen.append(version)
        for term in [t for t in self._sent if t >= len(points)]:
            del self._sent[term]
        return chosen


class PointsReceiver:
    """The points of each term last received in full, to resolve the references to them."""

    def __init__(self) -> None:
        self._received: Dict[int, Tuple[int, np.ndarray]] = {}   # term -> (version, points)

    def resolve(self, version: int, term: int, points_version: int,
                points: Optional[np.ndarray]) -> np.ndarray:
        """Term ``term``'s points in ``version``: ``points`` if ``points_version`` is
        ``version``, else those received in full with ``points_version``.

        :raises ValueError: on a reference to points not received, or to a later version.
        """
        if points_version == version:
            return points
        if points_version > version:
            raise ValueError(f'term {term} refers to the points of version {points_version}, '
                             f'later than its own ({version})')
        received = self._received.get(term)
        if received is None or received[0] != points_version:
            have = 'none' if received is None else f'those of version {received[0]}'
            raise ValueError(f'term {term} refers to the points of version {points_version}, '
                             f'not received ({have} held)')
        return received[1]

    def keep(self, version: int, points: List[np.ndarray], points_versions: List[int]) -> None:
        """Remember the points a valid ``version`` sent in full (call once it is accepted)."""
        for term, (term_points, points_version) in enumerate(zip(points, points_versions)):
            if points_version == version:
                self._received[term] = (version, term_points)
