"""The whole graph as real processes over real DDS in lockstep (issue 6, "must show").

Two lockstep runs of the same seed, one process per node and the default layout (the 1 kHz loop
in one process, recorded inside its publishers; the learner and the MPC beside it), recorded;
the in-process composition of the same modules with the same settings. A short fit schedule
(fit after 0.5 s of learning, applied 0.5 s later) puts a hyperparameter fit inside the runs, so
that determinism covers the fit worker too.
"""

import dataclasses
import math
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from fl_learning.model_points import PointsReceiver
from fl_learning.settings import LearningSettings
from fl_learning.wire import Wire
from fl_msgs.msg import AccelerationCommand
from fl_mpc.settings import PlannerSettings
from fl_sim.bag import read_info, read_topics
from fl_sim.composition import Composition, run_in_process
from fl_sim.graph import DEFAULT_LAYOUT, GraphOptions, run_graph
from fl_sim.recorded_run import BATCHES
from support import python_script
from support.bags import messages, stamp
from support.malformed import JOINTS, MALFORMED

pytestmark = pytest.mark.ros

SECONDS = 2.0
STEPS = 2000
PERIOD_NS = 1_000_000
FITS = {'first_fit_at': 0.5, 'fit_apply_delay': 0.5, 'fit_window': 0.5, 'max_fits': 1}


def lockstep(tmp: Path, name: str, layout: str, seconds: float = SECONDS, nodes: dict = None,
             **extra) -> GraphOptions:
    return GraphOptions(duration=seconds, layout=layout, seed=3, record=tmp / f'{name}.mcap',
                        run_dir=tmp / name, parameters={'learner': dict(FITS), **(nodes or {})},
                        progress=False, **extra)


def raw(bag: Path, topic: str) -> list:
    return [data for _, _, data in read_topics(bag, [topic], lambda data, _: data)[topic]]


@pytest.fixture(scope='module')
def runs(module_domain, tmp_path_factory):
    tmp = tmp_path_factory.mktemp('graph')
    results = {layout: run_graph(lockstep(tmp, layout, layout))
               for layout in ('separate', DEFAULT_LAYOUT)}
    for result in results.values():
        assert result.exit_code == 0, result.message
    return results


@pytest.fixture(scope='module')
def in_process():
    composition = Composition(learning=LearningSettings(**FITS))
    return run_in_process(dataclasses.replace(
        composition, plant=dataclasses.replace(composition.plant, seed=3)), STEPS)


@pytest.mark.parametrize('layout', ['separate', DEFAULT_LAYOUT])
def test_every_state_is_answered_and_every_step_recorded(runs, layout):
    bag = runs[layout].bag
    info = read_info(bag)
    assert info.finished
    assert sum(s.dropped for s in info.recorder_statistics().values()) == 0
    one_per_step = {'/joint_states': STEPS + 1, '/fl/torque_command': STEPS + 1,
                    '/fl/reference': STEPS + 1, '/fl_sim/ground_truth': STEPS,
                    '/fl_sim/applied_command': STEPS}
    got = messages(bag, *one_per_step, '/fl/samples')
    for topic, count in one_per_step.items():
        assert [stamp(m) for m in got[topic]] == [k * PERIOD_NS for k in range(count)], topic
    # a sample for every step the learner learns from
    assert [stamp(m) for m in got['/fl/samples']] == [
        k * PERIOD_NS for k in range(0, STEPS, LearningSettings().stride)]
    # the MPC: an initial command, then one plan per 5 ms period; /clock at 100 Hz
    plans = messages(bag, '/fl/acceleration_command')['/fl/acceleration_command']
    assert [p.status for p in plans[:1]] == [AccelerationCommand.STATUS_INITIAL]
    assert [p.valid_from.nanosec + p.valid_from.sec * 10**9 for p in plans[1:]] == \
        [(i + 1) * 5 * PERIOD_NS for i in range(STEPS // 5 + 1)]
    assert all(p.status == AccelerationCommand.STATUS_SOLVED for p in plans[1:])
    # a plan carries its whole horizon; the preview of a tick goes out one tick ahead
    horizon = PlannerSettings().horizon
    assert all(len(p.qdd_following) == 7 * (horizon - 1) for p in plans)
    previews = messages(bag, '/fl/reference_preview')['/fl/reference_preview']
    assert [stamp(p) for p in previews] == [i * 5 * PERIOD_NS for i in range(STEPS // 5 + 2)]
    assert info.message_counts['/clock'] == STEPS // 10 + 1
    # the derived streams travel in batches of 10 steps (the samples in those their inputs
    # complete: split where the inputs come from several processes), the throttled state every 5 ms
    for topic in BATCHES:
        assert info.message_counts[topic] == STEPS // 10 or (
            topic == '/fl/samples' and layout == 'separate' and
            STEPS // 10 < info.message_counts[topic] < STEPS // 2), topic
    assert info.message_counts['/joint_states_throttle'] == STEPS // 5 + 1


def test_samples_flow_and_the_gp_grows_fits_and_compensates(runs):
    got = messages(runs['separate'].bag, '/fl/samples', '/fl/learner_status', '/fl/torque_command',
                   '/fl/mismatch_model')
    assert all(s.usable for s in got['/fl/samples']), {s.unusable_reason for s in got['/fl/samples']}
    sizes = [s.active_set_size for s in got['/fl/learner_status']]
    # It grows from empty; a fitted model on the velocity features explains these 2 s with a few
    # tens of points (without them it took about three times as many).
    assert sizes[0] == 0 and 10 <= sizes[-1] <= got['/fl/learner_status'][-1].active_set_capacity
    assert got['/fl/learner_status'][-1].hyperparameter_fits == 1
    compensation = np.array([c.compensation for c in got['/fl/torque_command']])
    assert np.abs(compensation[:2]).max() == 0.0 and np.abs(compensation[-1]).max() > 0.1
    # a model version every model_period, each command naming the one valid at its state
    period = round(LearningSettings().model_period * 1000)
    delay = round(LearningSettings().model_delay * 1000)
    versions = got['/fl/mismatch_model']
    assert [v.version for v in versions] == list(range(STEPS // period + 1))
    assert [c.model_version for c in got['/fl/torque_command']] == \
        [max(0, (k - delay) // period) for k in range(STEPS + 1)]
    # the versions whose points are unchanged go without them, and every one resolves in order
    assert sum(t.points_version < v.version for v in versions for t in v.terms) > len(versions) / 2
    wire, receiver = Wire(JOINTS), PointsReceiver()
    read = [wire.read_model(data, receiver).version
            for data in raw(runs['separate'].bag, '/fl/mismatch_model')]
    assert read == list(range(len(versions)))


def test_same_seed_gives_the_same_joint_states_bit_for_bit_in_any_layout(runs):
    separate, default = (raw(runs[layout].bag, '/joint_states')
                         for layout in ('separate', DEFAULT_LAYOUT))
    assert len(separate) == STEPS + 1 and separate == default


def test_the_graph_equals_the_in_process_composition(runs, in_process):
    got = messages(runs['separate'].bag, '/joint_states', '/fl/torque_command')
    q = np.array([m.position for m in got['/joint_states']])[:STEPS]
    qd = np.array([m.velocity for m in got['/joint_states']])[:STEPS]
    tau = np.array([m.effort for m in got['/fl/torque_command']])[:STEPS]
    assert in_process.samples_absorbed[-1] > 400
    np.testing.assert_allclose(q, in_process.q_measured, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, in_process.qd_measured, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tau, in_process.tau, rtol=0, atol=1e-12)


def test_a_sample_window_in_the_graph_equals_the_in_process_one(module_domain, tmp_path):
    """dataset sample_window 4: a sample per learnt step k (every stride-th) over
    [t_{k-3}, t_{k+1}], the first unusable, and the same loop as in process to the last bit."""
    window, steps = 4, 1000
    result = run_graph(lockstep(tmp_path, 'window', DEFAULT_LAYOUT, seconds=steps / 1000,
                                nodes={'dataset': {'sample_window': window}}))
    assert result.exit_code == 0, result.message
    composition = Composition(learning=LearningSettings(**FITS, sample_window=window))
    expected = run_in_process(dataclasses.replace(
        composition, plant=dataclasses.replace(composition.plant, seed=3)), steps)
    drops = {t: s.dropped for t, s in read_info(result.bag).recorder_statistics().items() if s.dropped}
    assert not drops, drops
    got = messages(result.bag, '/joint_states', '/fl/samples', '/fl/torque_command')
    samples, learnt = got['/fl/samples'], range(0, steps, LearningSettings().stride)
    assert [stamp(s) for s in samples] == [(k - window + 1) * PERIOD_NS for k in learnt]
    assert [s.next_stamp.sec * 10**9 + s.next_stamp.nanosec for s in samples] == \
        [(k + 1) * PERIOD_NS for k in learnt]
    assert [s.usable for s in samples] == [k >= window - 1 for k in learnt]
    assert expected.samples_absorbed[-1] > 200
    q = np.array([m.position for m in got['/joint_states']])[:steps]
    tau = np.array([m.effort for m in got['/fl/torque_command']])[:steps]
    np.testing.assert_allclose(q, expected.q_measured, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tau, expected.tau, rtol=0, atol=1e-12)


def test_a_racing_publisher_of_torque_commands_is_ignored_and_reported(runs, tmp_path):
    """Default layout: the plant has claimed /fl/torque_command from the controller in its process;
    another process answering every state first with zero torques changes nothing, and the log
    names it."""
    racer = subprocess.Popen(python_script('race_commands.py'), stdout=subprocess.DEVNULL,
                             stderr=subprocess.STDOUT)
    try:
        time.sleep(2.0)
        result = run_graph(lockstep(tmp_path, 'raced', DEFAULT_LAYOUT, seconds=1.0))
    finally:
        racer.send_signal(signal.SIGINT)
        try:
            racer.wait(10)
        except subprocess.TimeoutExpired:
            racer.kill()
            raise
    assert result.exit_code == 0, result.message
    got = messages(result.bag, '/joint_states')['/joint_states']
    clean = messages(runs[DEFAULT_LAYOUT].bag, '/joint_states')['/joint_states']
    assert len(got) == 1001
    assert [m.position.tolist() for m in got] == [m.position.tolist() for m in clean[:1001]]
    log = next(path for label, path in result.logs.items() if 'plant' in label.split('+'))
    assert 'racing_controller in another process ignored' in log.read_text()


def valid_state(msg) -> bool:
    return (tuple(msg.name) == JOINTS and len(msg.position) == len(JOINTS)
            and all(math.isfinite(v) and abs(v) < 1e100 for v in (*msg.position, *msg.velocity)))


def test_malformed_input_on_every_subscribed_topic_is_refused_counted_and_changes_nothing(
        runs, processes, tmp_path):
    injector = subprocess.Popen(python_script('publish_malformed.py'), stdout=subprocess.DEVNULL,
                                stderr=subprocess.STDOUT)
    try:
        time.sleep(2.0)
        result = run_graph(lockstep(tmp_path, 'malformed', 'separate', seconds=1.0))
    finally:
        injector.send_signal(signal.SIGINT)
        try:
            injector.wait(10)
        except subprocess.TimeoutExpired:
            injector.kill()   # never left publishing on a domain that another test takes next
            raise
    assert result.exit_code == 0, result.message
    got = messages(result.bag, '/joint_states', '/fl_sim/plant_status', '/fl/dataset_status',
                   '/fl/learner_status', '/fl/controller_status', '/fl_sim/ground_truth')
    clean = messages(runs['separate'].bag, '/joint_states', '/fl_sim/ground_truth')
    states = [m for m in got['/joint_states'] if valid_state(m)]
    assert len(states) == 1001 < len(got['/joint_states'])
    assert [m.position.tolist() for m in states] == \
        [m.position.tolist() for m in clean['/joint_states'][:1001]]
    applied = np.array([m.effort for m in got['/fl_sim/ground_truth']])
    assert np.isfinite(applied).all()
    np.testing.assert_array_equal(applied, [m.effort for m in clean['/fl_sim/ground_truth'][:1000]])
    assert got['/fl_sim/plant_status'][-1].commands_rejected > 0
    assert got['/fl/dataset_status'][-1].inputs_rejected > 0
    assert got['/fl/learner_status'][-1].samples_rejected > 0
    assert got['/fl/controller_status'][-1].inputs_rejected > 0
    logs = {label: path.read_text() for label, path in result.logs.items()}
    for topic, (_, _, nodes) in MALFORMED.items():
        for node in nodes:
            assert f'rejected {topic} (' in logs[node], f'{node} did not report {topic}'
            if topic not in ('/fl/mismatch_model', '/fl/reference_trajectory'):   # no own bounds
                assert f'rejected {topic} (out_of_bounds' in logs[node], \
                    f'{node} did not report an absurd {topic}'
