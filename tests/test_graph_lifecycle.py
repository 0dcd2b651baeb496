"""A graph's life as a user sees it: a dead node or a signal stops the run cleanly and says so,
and a graph refuses a domain that another graph is on, before it starts or while it runs."""

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fl_sim.bag import read_info
from fl_sim.graph import GraphOptions, run_graph
from fl_sim.processes import child_pids

pytestmark = pytest.mark.ros


@contextlib.contextmanager
def graph_process(tmp_path: Path, name: str, *arguments: str, until: str = 'starting the plant'):
    """An fl_graph process with ``arguments`` and its output file, once ``until`` is in it;
    killed on leaving the block if it still runs."""
    output = tmp_path / f'{name}.out'
    with open(output, 'w') as out:
        graph = subprocess.Popen([sys.executable, '-m', 'fl_sim.graph', '--run-dir',
                                  str(tmp_path / name), *arguments],
                                 stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 90
        while until not in output.read_text() and time.monotonic() < deadline:
            assert graph.poll() is None, output.read_text()
            time.sleep(0.2)
        yield graph, output
    finally:
        if graph.poll() is None:
            graph.kill()


def test_a_node_killed_mid_run_is_named_and_the_bag_stays_readable(tmp_path):
    bag = tmp_path / 'killed.mcap'
    with graph_process(tmp_path, 'run', '--duration', '60', '--record', str(bag),
                       until='sim ') as (graph, output):
        learning = [pid for pid in child_pids(graph.pid)   # the dataset and learner's process
                    if 'learner' in Path(f'/proc/{pid}/cmdline').read_text().split('\0')]
        assert len(learning) == 1, output.read_text()
        os.kill(learning[0], signal.SIGKILL)
        code = graph.wait(60)
    text = output.read_text()
    assert code != 0 and 'FAILED: dataset+learner died' in text, text
    info = read_info(bag)
    assert info.finished and info.message_counts['/joint_states'] > 100


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_run_cleanly_and_says_so(tmp_path, stop):
    bag = tmp_path / 'stopped.mcap'
    with graph_process(tmp_path, 'run', '--duration', '60', '--gp', 'off', '--record', str(bag),
                       until='sim ') as (graph, output):
        children = child_pids(graph.pid)
        graph.send_signal(stop)
        code = graph.wait(60)
    text = output.read_text()
    assert code == 1 and 'FAILED: stopped by SIGINT/SIGTERM at sim t = ' in text, text
    assert not [pid for pid in children if Path(f'/proc/{pid}').exists()]   # nodes stopped
    info = read_info(bag)
    assert info.finished and info.message_counts['/joint_states'] > 100


def test_a_graph_is_refused_before_it_starts_a_node_on_a_domain_with_a_plant(
        tmp_path, processes, ros_domain):
    stray = processes('fl_sim', 'plant')
    assert stray.wait_for_log('plant ready', 60), stray.log()
    result = run_graph(GraphOptions(duration=1.0, gp='none', run_dir=tmp_path, progress=False))
    assert result.exit_code == 1 and result.failed_node == 'fl_graph'
    # refused on the first of the plant's endpoints discovery shows
    plant = r'(/joint_states|/joint_states_throttle|/fl_sim/applied_command): plant ×1'
    assert re.fullmatch(rf'another graph is on ROS_DOMAIN_ID {ros_domain} \(publishers '
                        rf'{plant}(, {plant})*\): give each run a domain of its own',
                        result.message), result.message
    assert result.logs == {} and result.plant_status is None   # nothing started, nothing read


def test_a_graph_fails_when_another_plant_joins_its_domain(tmp_path, processes):
    with graph_process(tmp_path, 'first', '--duration', '60', '--gp', 'off') as (first, output):
        processes('fl_sim', 'plant', ['--ros-args', '-p', 'use_sim_time:=true'])
        code = first.wait(60)
    text = output.read_text()
    assert code == 1 and 'FAILED: another graph is on ROS_DOMAIN_ID' in text, text
    # the second plant's endpoints are discovered one by one: the first one seen fails the run
    assert re.search(r'\(publishers (/joint_states|/joint_states_throttle|/fl_sim/applied_command): '
                     r'plant ×2', text), text


def test_a_safety_stop_ends_the_run_non_zero_with_its_reason_and_the_bag_finished(
        tmp_path, ros_domain):
    """The paper's task moves at up to ~60 % of the iiwa's velocity limits: a monitor set to 10 %
    of them stops it early."""
    bag = tmp_path / 'stopped.mcap'
    result = run_graph(GraphOptions(duration=5.0, gp='none', record=bag, run_dir=tmp_path,
                                    progress=False,
                                    parameters={'plant': {'safety_velocity_factor': 0.1}}))
    assert result.exit_code == 1 and result.failed_node.startswith('plant'), result.message
    assert re.match(r'safety stop at t = \d+\.\d{3} s: iiwa_joint_\d at -?\d+\.\d+ rad/s, beyond '
                    r'0\.1 x its velocity limit', result.message), result.message
    assert result.plant_status.safety_stop and result.sim_time < 2.0
    info = read_info(bag)
    assert info.finished and info.message_counts['/joint_states'] > 10
