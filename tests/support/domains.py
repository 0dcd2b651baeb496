"""A ROS_DOMAIN_ID reserved machine-wide with a file lock, so that parallel test runs (two
clones, CI beside a developer) never cross-talk."""

import fcntl
import os
import random
from pathlib import Path
from typing import IO, Tuple

DOMAIN_LOCK_DIR = Path('/tmp/fl_ros_domain_locks')
# Fast DDS maps domain d to UDP ports 7400 + 250 d + ...; ids above 232 overflow the port range.
DOMAIN_IDS = range(1, 232)


_reserved = 0   # reservations made by this process so far


def reserve_domain() -> Tuple[int, IO]:
    """(domain id, lock handle): the id is ours until the handle is closed.

    Successive reservations of one process take successive ids of its shuffled order, so a test
    never reuses the domain of the test before it, where a killed node's participant may linger.
    """
    global _reserved
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    ids = list(DOMAIN_IDS)
    random.Random(os.getpid()).shuffle(ids)
    start = _reserved % len(ids)
    _reserved += 1
    for domain in ids[start:] + ids[:start]:
        handle = open(DOMAIN_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError('no free ROS_DOMAIN_ID left')
