"""A ROS_DOMAIN_ID reserved machine-wide with a file lock, so that parallel test runs (two
clones, CI beside a developer, the test workers of one run) never cross-talk."""

import fcntl
import os
import random
import time
from pathlib import Path
from typing import IO, Optional, Tuple

DOMAIN_LOCK_DIR = Path('/tmp/fl_ros_domain_locks')
# Fast DDS maps domain d to UDP ports 7400 + 250 d + ...; ids above 232 overflow the port range.
DOMAIN_IDS = range(1, 232)
#: [s] a released domain rests this long before anyone takes it again, while another is free: a
#: node killed by a test stays on the domain until its participant's lease (Fast DDS: 20 s) runs
#: out. Unit tests take domains faster than that; when every free one rests, the one resting
#: longest is taken.
REST = 25.0


_reserved = 0   # reservations made by this process so far


def reserve_domain() -> Tuple[int, IO]:
    """(domain id, lock handle): the id is ours until :func:`release_domain`.

    Successive reservations of one process take successive ids of its shuffled order, so a test
    never reuses the domain of the test before it, where a killed node's participant may linger.
    """
    global _reserved
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    ids = list(DOMAIN_IDS)
    random.Random(os.getpid()).shuffle(ids)
    start = _reserved % len(ids)
    _reserved += 1
    resting = []   # (release time, domain) of the free domains released a moment ago
    for domain in ids[start:] + ids[:start]:
        handle = _lock(domain)
        if handle is None:
            continue
        handle.seek(0)
        released = float(handle.read().strip() or 0.0)
        if time.time() - released < REST:
            resting.append((released, domain))
            handle.close()
            continue
        return domain, handle
    for _, domain in sorted(resting):   # every free domain rests: the one resting longest
        handle = _lock(domain)
        if handle is not None:
            return domain, handle
    raise RuntimeError('no free ROS_DOMAIN_ID left')


def _lock(domain: int) -> Optional[IO]:
    """The locked handle of ``domain``'s lock file, or None if another process holds it."""
    handle = open(DOMAIN_LOCK_DIR / f'{domain}.lock', 'a+')   # created if missing, kept
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    return handle


def release_domain(handle: IO) -> None:
    """Give back a domain of :func:`reserve_domain`; it rests :data:`REST` s from now (the
    release time is the lock file's content)."""
    handle.truncate(0)
    handle.write(repr(time.time()))
    handle.close()
