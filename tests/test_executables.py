"""Every node executable is installed where ``ros2 run`` looks, starts, declares its
parameters and exits 0 within 2 s of SIGINT."""

import signal
import time
from pathlib import Path

import pytest
from rcl_interfaces.srv import ListParameters

from fl_sim.processes import executable_path
from support import spin_until

ROOT = Path(__file__).resolve().parents[1]

# executable -> (node name, parameters it must declare)
EXECUTABLES = {
    ('fl_sim', 'plant'): ('plant', {'mode', 'rate', 'seed'}),
    ('fl_learning', 'controller'): ('controller', {'robot_description', 'compensation'}),
    ('fl_learning', 'dataset'): ('dataset', {'robot_description'}),
    ('fl_learning', 'learner'): ('learner', {'robot_description', 'gp', 'model_period',
                                             'model_delay'}),
    ('fl_mpc', 'mpc'): ('mpc', {'rate', 'horizon'}),
    ('fl_mpc', 'reference'): ('reference', set()),
}


@pytest.mark.parametrize('package,executable', sorted(EXECUTABLES))
def test_installed_where_ros2_run_looks(package, executable):
    expected = ROOT / 'ros_ws' / 'install' / package / 'lib' / package / executable
    assert executable_path(package, executable) == expected


def list_parameters(node, node_name, timeout=15.0):
    client = node.create_client(ListParameters, f'/{node_name}/list_parameters')
    deadline = time.monotonic() + timeout
    while not client.wait_for_service(timeout_sec=0.1):
        assert time.monotonic() < deadline, f'/{node_name}/list_parameters never appeared'
    # A request sent while the node is still being constructed may be served late: ask again
    # every few seconds, as a tool would.
    while time.monotonic() < deadline + timeout:
        future = client.call_async(ListParameters.Request())
        if spin_until(node, future.done, 5.0):
            return set(future.result().result.names)
        client.remove_pending_request(future)
    raise AssertionError(f'/{node_name}/list_parameters did not answer')


@pytest.mark.ros
@pytest.mark.parametrize('package,executable', sorted(EXECUTABLES))
def test_starts_declares_parameters_and_stops_on_sigint(package, executable, processes, ros_node):
    node_name, required = EXECUTABLES[(package, executable)]
    process = processes(package, executable)
    names = list_parameters(ros_node, node_name)
    assert required <= names, f'missing parameters: {required - names}'
    assert process.alive(), process.log()
    started = time.monotonic()
    code = process.stop(timeout=2.0, sig=signal.SIGINT)
    assert time.monotonic() - started < 2.0, process.log()
    assert code == 0, process.log()


@pytest.mark.ros
def test_a_process_that_does_not_stop_writes_its_stacks_before_it_is_killed(processes, ros_node):
    """stop() escalates: after its timeout the process dumps every thread's stack into its
    log (SIGUSR1, faulthandler), then it is killed. Signal 0 asks nothing, so it never stops."""
    process = processes('fl_learning', 'dataset')
    list_parameters(ros_node, 'dataset')
    code = process.stop(timeout=0.5, sig=0)
    assert code == -signal.SIGKILL
    log = process.log()
    assert 'Current thread' in log and 'node_runtime.py' in log, log[-2000:]
