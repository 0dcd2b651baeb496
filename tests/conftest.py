"""Fixtures for integration tests: an rclpy node in the test process, node processes."""

import os

import pytest
import rclpy

from fl_sim.processes import NodeProcess
from support.domains import release_domain, reserve_domain


@pytest.fixture
def ros_node(ros_domain):
    """An rclpy node in the test process, on the test's own domain."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = rclpy.create_node(f'test_probe_{os.getpid()}', context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.fixture
def processes(tmp_path):
    """Start node processes; every one still running at teardown is stopped."""
    started = []

    def start(package, executable, arguments=(), env=None):
        process = NodeProcess(package, executable, tmp_path / f'{package}.{executable}.log',
                              list(arguments), env).start()
        started.append(process)
        return process

    yield start
    for process in started:
        process.stop(timeout=5.0)


@pytest.fixture(scope='module')
def module_domain():
    """A ROS_DOMAIN_ID for graph runs shared by the tests of a module (set in the environment
    while the module's fixtures run; each test still gets its own for what it starts itself)."""
    domain, handle = reserve_domain()
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', str(domain))
        patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        yield domain
    release_domain(handle)
