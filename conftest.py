"""Test isolation shared by every test of the repository.

Each test runs on its own ROS_DOMAIN_ID, reserved machine-wide with a file lock so that parallel
test runs (two clones, CI beside a developer) never cross-talk, and with discovery kept on this
machine. Child processes inherit the environment.
"""

import pytest

from support.domains import release_domain, reserve_domain


@pytest.fixture(autouse=True)
def ros_domain(monkeypatch):
    """Reserve a ROS_DOMAIN_ID for this test and set localhost-only discovery."""
    domain, handle = reserve_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        yield domain
    finally:
        release_domain(handle)
