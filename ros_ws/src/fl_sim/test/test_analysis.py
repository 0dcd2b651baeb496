"""``fl_bag analyze`` on a synthetic bag whose every metric is known by construction: constant
tracking error with a payload spike, biased Gramian estimate, FL and compensation errors that
shrink window by window, status topics with known values; plus bad input and the figures."""

import json

import numpy as np
import pytest
from fl_msgs.msg import (AccelerationCommand, ControllerStatus, DatasetStatus, GroundTruth,
                         GroundTruthBatch, LearnerStatus, LearningSample, LearningSampleBatch,
                         PlantStatus, TorqueCommand)
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from fl_learning.robot_model import RobotModel
from fl_sim.analysis import main
from fl_sim.bag import (RECORDER_STATISTICS, BagWriter, TopicStatistics,
                        statistics_metadata)
from fl_sim.description import iiwa7_urdf
from fl_sim.recorded_run import load_run
from fl_sim.run_metrics import analyze

WALL_START = 1_700_000_000_000_000_000  # [ns] log time of step 0; the wall clock runs 2x sim
ORIGIN = 100.0                          # [s] sim time of step 0
STEPS = 3000                            # N plant steps of T = 1 ms
ATTACH = 1500                           # payload attached from this step on ...
SPIKE = 200                             # ... and the tracking error is 5x for this many steps
MISSING_REFERENCE = 1234                # the one step without a /fl/reference message
JOINTS = [f'iiwa_joint_{j}' for j in range(1, 8)]
Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.5, 0.0])
AMPLITUDE = np.array([0.3, 0.2, 0.3, 0.2, 0.3, 0.2, 0.0])  # joint 7 at rest
TRACKING = 1e-3 * np.arange(1, 8)        # c = q_d − q_true [rad] (5c in the spike)
ENCODER = 2e-4 * np.arange(7, 0, -1)     # q_measured − q_true [rad]
GRAMIAN_BIAS = 1e-4 * np.arange(1, 8)    # q̈_g − q̈_mean [rad/s²]
START_BIAS = 3e-2 * np.arange(1, 8)      # q̈(t_k) − q̈_mean [rad/s²]
FL_ERROR = 0.1 * np.arange(1, 8)         # q̈_d − q̈_mean [rad/s²] in the first second ...
FL_DECAY = (1.0, 0.5, 0.25)              # ... times this in seconds 1, 2, 3
COMPENSATION_ERROR = (0.8, 0.4, 0.1)     # f = (1 − r) m in seconds 1, 2, 3
UNUSABLE = 'torque saturated'            # every sample with k % 10 == 3
BATCH = 10                               # ground truth and samples per batch message


def stamped(message, k: int):
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(
        int(round(ORIGIN * 1e9)) + k * 1_000_000, 1_000_000_000)
    return message


def lists(**arrays) -> dict:
    return {name: np.asarray(value, dtype=float).tolist() for name, value in arrays.items()}


def signals(k: int) -> dict:
    """Everything of step k."""
    t = k * 1e-3
    reference = Q0 + AMPLITUDE * np.sin(np.pi * t)
    spike = 5.0 if ATTACH <= k < ATTACH + SPIKE else 1.0
    qdd_mean = np.sin(t + np.arange(7))
    mismatch = 2.0 * np.sin(3.0 * t + np.arange(7)) + 0.5
    window = min(k // 1000, 2)
    return dict(reference=reference, true=reference - spike * TRACKING, qdd_mean=qdd_mean,
                qdd_desired=qdd_mean + FL_ERROR * FL_DECAY[window], mismatch=mismatch,
                compensation=(1.0 - COMPENSATION_ERROR[window]) * mismatch)


def messages(k: int, steps: int, attach: int):
    """(topic, message) of step k: the loop topics, and the status topics at their rates."""
    s = signals(k)
    yield '/joint_states', stamped(JointState(name=JOINTS, **lists(
        position=s['true'] + ENCODER, velocity=np.zeros(7), effort=np.zeros(7))), k)
    if k != MISSING_REFERENCE:
        yield '/fl/reference', stamped(JointState(name=JOINTS, **lists(
            position=s['reference'], velocity=np.zeros(7))), k)
    yield '/fl/torque_command', stamped(TorqueCommand(name=JOINTS, **lists(
        effort=s['mismatch'], effort_nominal=np.zeros(7), compensation=s['compensation'],
        qdd_desired=s['qdd_desired'])), k)
    if k < steps:
        yield '/fl_sim/ground_truth', stamped(GroundTruth(
            name=JOINTS, payload_attached=k >= attach, **lists(
                qdd_mean=s['qdd_mean'], qdd_start=s['qdd_mean'] + START_BIAS,
                mismatch_torque=s['mismatch'], position=s['true'], velocity=np.zeros(7),
                effort=s['mismatch'], friction_torque=np.zeros(7))), k)
        usable = k % 10 != 3
        arrays = lists(q=s['true'], qd=np.zeros(7), qdd_desired=s['qdd_desired'],
                       qdd_gramian=s['qdd_mean'] + GRAMIAN_BIAS, compensation=s['compensation'],
                       target=s['mismatch']) if usable else {}
        sample = stamped(LearningSample(
            name=JOINTS, usable=usable, unusable_reason='' if usable else UNUSABLE, **arrays), k)
        sample.next_stamp = stamped(LearningSample(), k + 1).header.stamp
        yield '/fl/samples', sample
    if k < steps and k % 5 == 0:
        plan = k // 5
        if k == 0:
            yield '/fl/acceleration_command', stamped(AccelerationCommand(
                name=JOINTS, status=AccelerationCommand.STATUS_INITIAL, **lists(
                    qdd_desired=np.zeros(7))), k)
        yield '/fl/acceleration_command', stamped(AccelerationCommand(
            name=JOINTS, solve_time_us=float(plan), iterations=plan % 7,
            status=AccelerationCommand.STATUS_FALLBACK if k % 500 == 250
            else AccelerationCommand.STATUS_SOLVED, **lists(qdd_desired=s['qdd_desired'])), k)
    if k % 100 == 0:
        yield '/fl/learner_status', stamped(LearnerStatus(
            samples_received=k, active_set_size=k // 100, active_set_capacity=50,
            hyperparameter_fits=int(k >= 2000), model='sparse', update_time_us=2 * (100 + k / 100),
            update_time_us_p99=300 + k / 100, name=JOINTS,
            **lists(residual_rms=np.full(7, 0.25), target_rms=np.full(7, 2.0))), k)
        yield '/fl/controller_status', stamped(ControllerStatus(
            mode='lockstep', compensation_enabled=True, model_version=k // 50,
            predict_time_us=100 + k / 100, predict_time_us_p99=200 + k / 100), k)
    if k % 100 == 0 and k > 0:
        yield '/fl_sim/plant_status', stamped(PlantStatus(
            mode='lockstep', steps=k, commands_received=k, steps_saturated=7,
            real_time_factor=0.5, finished=k == steps), k)
    if k == steps:
        yield '/fl/dataset_status', stamped(DatasetStatus(
            transitions=steps - 1, samples_published=steps, samples_unusable=steps // 10,
            drop_reasons=['late', 'invalid'], drop_counts=[3, 1]), k)


TYPES = {'/joint_states': 'sensor_msgs/msg/JointState',
         '/fl/reference': 'sensor_msgs/msg/JointState',
         '/fl/torque_command': 'fl_msgs/msg/TorqueCommand',
         '/fl_sim/ground_truth': 'fl_msgs/msg/GroundTruthBatch',
         '/fl/samples': 'fl_msgs/msg/LearningSampleBatch',
         '/fl/acceleration_command': 'fl_msgs/msg/AccelerationCommand',
         '/fl/learner_status': 'fl_msgs/msg/LearnerStatus',
         '/fl/controller_status': 'fl_msgs/msg/ControllerStatus',
         '/fl_sim/plant_status': 'fl_msgs/msg/PlantStatus',
         '/fl/dataset_status': 'fl_msgs/msg/DatasetStatus',
         '/robot_description': 'std_msgs/msg/String'}


# Topics that travel in batches of BATCH steps: their batch type and its sequence field.
BATCHES = {'/fl_sim/ground_truth': (GroundTruthBatch, 'steps'),
           '/fl/samples': (LearningSampleBatch, 'samples')}


def write_run(path, steps: int = STEPS, attach: int = ATTACH, finish: bool = True):
    """The synthetic run: steps k = 0 … steps (the last without ground truth), log time
    WALL_START + 2 t_k, the batch topics every BATCH steps and at the end; recorder statistics
    with 2 drops on /fl/samples if ``finish``, else a bag cut short like after SIGKILL."""
    bag = BagWriter(path, chunk_size=1 << 16)
    channels = {topic: bag.add_topic(topic, type_name) for topic, type_name in TYPES.items()}
    bag.write(channels['/robot_description'], WALL_START, serialize_message(
        String(data=iiwa7_urdf())))
    pending = {topic: [] for topic in BATCHES}
    for k in range(steps + 1):
        log_time = WALL_START + 2 * k * 1_000_000
        for offset, (topic, message) in enumerate(messages(k, steps, attach)):
            if topic in BATCHES:
                pending[topic].append(message)
                continue
            bag.write(channels[topic], log_time + offset, serialize_message(message))
        for topic, (batch_type, field) in BATCHES.items():
            if pending[topic] and (k % BATCH == BATCH - 1 or k == steps):
                batch = batch_type(header=pending[topic][-1].header, **{field: pending[topic]})
                bag.write(channels[topic], log_time + 100, serialize_message(batch))
                pending[topic] = []
    if not finish:
        bag.flush()
        return path
    bag.add_metadata(RECORDER_STATISTICS, statistics_metadata(
        {'/fl/samples': TopicStatistics(received=steps, sequence_gaps=2),
         '/joint_states': TopicStatistics(received=steps + 1)}))
    bag.close()
    return path


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    return load_run(write_run(tmp_path_factory.mktemp('analysis') / 'run.mcap'))


@pytest.fixture(scope='module')
def metrics(run):
    return analyze(run, last_seconds=0.5)


def rms(x, axis=0):
    return np.sqrt(np.mean(np.square(x), axis=axis))


def test_run_arrays_are_on_the_step_grid(run):
    assert run.joint_names == tuple(JOINTS) and run.period == pytest.approx(1e-3)
    assert run.steps == STEPS and run.t.shape == (STEPS + 1,)
    assert run.t[0] == pytest.approx(ORIGIN) and run.t[-1] == pytest.approx(ORIGIN + 3.0)
    assert np.isnan(run.q_reference[MISSING_REFERENCE]).all()
    assert np.isnan(run.q_true[STEPS]).all() and np.isfinite(run.qdd_desired[STEPS]).all()
    np.testing.assert_allclose(run.q_true[10], signals(10)['true'], rtol=0, atol=0)
    assert np.isnan(run.qdd_gramian[3]).all() and np.isfinite(run.qdd_gramian[4]).all()
    assert run.payload_attached.sum() == STEPS - ATTACH and run.payload_attached[ATTACH]


def test_tracking_error_of_true_and_measured_positions(metrics):
    tracking = metrics['tracking']
    assert tracking['moving'] == [True] * 6 + [False]
    np.testing.assert_allclose(tracking['reference_amplitude_rad'], AMPLITUDE, atol=1e-6)
    last, whole = tracking['true']['last'], tracking['true']['whole']
    np.testing.assert_allclose(last['rms_rad'], TRACKING, rtol=1e-9)
    np.testing.assert_allclose(last['max_mrad'], TRACKING * 1e3, rtol=1e-9)
    # whole run: 5c over SPIKE steps, c over the others (one step has no reference)
    spread = np.sqrt((STEPS - 1 - SPIKE + 25 * SPIKE) / (STEPS - 1))
    np.testing.assert_allclose(whole['rms_mrad'], TRACKING * 1e3 * spread, rtol=1e-9)
    np.testing.assert_allclose(whole['max_rad'], 5 * TRACKING, rtol=1e-9)
    assert last['rms_norm_mrad'] == pytest.approx(np.linalg.norm(TRACKING[:6]) * 1e3, rel=1e-9)
    np.testing.assert_allclose(tracking['measured']['last']['rms_rad'],
                               np.abs(TRACKING - ENCODER), rtol=1e-9)
    assert metrics['window'] == {'last_s': 0.5, 'requested_s': 0.5,
                                 'start_s': pytest.approx(ORIGIN + 2.5)}


def test_cartesian_error_is_the_forward_kinematics_difference(metrics):
    model = RobotModel.from_urdf_string(iiwa7_urdf())
    error = np.array([model.tip_position(signals(k)['true'])
                      - model.tip_position(signals(k)['reference']) for k in range(2500, STEPS)])
    last = metrics['cartesian']['last']
    assert metrics['cartesian']['frame'] == 'iiwa_flange'
    np.testing.assert_allclose(last['rms_mm'], rms(error) * 1e3, rtol=1e-9)
    assert last['max_norm_mm'] == pytest.approx(np.linalg.norm(error, axis=1).max() * 1e3,
                                                rel=1e-9)
    assert 0.1 < last['rms_norm_mm'] < 10


def test_gramian_error_over_the_usable_samples(metrics):
    gramian = metrics['gramian']
    assert gramian['usable_samples'] == STEPS * 9 // 10
    assert gramian['unusable_samples'] == {UNUSABLE: STEPS // 10}
    np.testing.assert_allclose(gramian['vs_mean']['rms_rad_s2'], GRAMIAN_BIAS, rtol=1e-6)
    np.testing.assert_allclose(gramian['vs_mean']['max_rad_s2'], GRAMIAN_BIAS, rtol=1e-6)
    np.testing.assert_allclose(gramian['vs_start']['rms_rad_s2'], START_BIAS - GRAMIAN_BIAS,
                               rtol=1e-9)


def test_fl_error_shrinks_window_by_window(metrics):
    fl = metrics['fl']
    np.testing.assert_allclose(fl['last']['rms_rad_s2'], FL_ERROR * FL_DECAY[2], rtol=1e-9)
    np.testing.assert_allclose(fl['windows']['rms_all_rad_s2'], rms(FL_ERROR) * np.array(FL_DECAY),
                               rtol=1e-9)
    np.testing.assert_allclose(fl['windows']['rms_rad_s2'], np.outer(FL_DECAY, FL_ERROR),
                               rtol=1e-9)
    np.testing.assert_allclose(fl['windows']['t_start_s'], ORIGIN + np.arange(3))
    np.testing.assert_allclose(fl['windows']['t_end_s'], ORIGIN + np.arange(1, 4))


def test_compensation_relative_error(metrics):
    compensation = metrics['compensation']
    np.testing.assert_allclose(compensation['windows']['relative_error'], COMPENSATION_ERROR,
                               rtol=1e-9)
    last = compensation['last']
    assert last['relative_error'] == pytest.approx(COMPENSATION_ERROR[2], rel=1e-9)
    np.testing.assert_allclose(last['ratio'], COMPENSATION_ERROR[2], rtol=1e-9)
    mismatch = np.array([signals(k)['mismatch'] for k in range(2500, STEPS)])
    np.testing.assert_allclose(last['mismatch_rms_nm'], rms(mismatch), rtol=1e-9)


def test_learner_and_mpc_statistics(metrics):
    learner = metrics['learner']
    assert (learner['active_set_size'], learner['active_set_capacity']) == (30, 50)
    assert (learner['hyperparameter_fits'], learner['samples_received']) == (1, STEPS)
    # statuses after the first sample: k = 100 … 3000, predict time 100 + k / 100 µs
    assert learner['predict_time_us'] == {'p50': pytest.approx(115.5), 'max': 130.0}
    assert learner['update_time_us'] == {'p50': pytest.approx(231.0), 'max': 260.0}
    assert learner['update_time_us_p99_max'] == 330.0
    assert learner['residual_rms'] == [0.25] * 7
    mpc = metrics['mpc']
    assert mpc['status'] == {'SOLVED': 594, 'FALLBACK': 6, 'FAILED': 0, 'INITIAL': 1,
                             'UNKNOWN': 0}
    assert mpc['solve_time_us'] == {'p50': pytest.approx(299.5), 'p99': pytest.approx(593.01),
                                    'max': 599.0}


def test_timing_counts_and_coverage(metrics):
    timing = metrics['timing']
    assert timing['steps'] == STEPS
    assert timing['sim_duration_s'] == pytest.approx(3.0)
    assert timing['wall_duration_s'] == pytest.approx(6.0)
    assert timing['real_time_factor'] == pytest.approx(0.5)
    assert timing['plant']['steps_saturated'] == 7 and timing['plant']['finished']
    assert timing['recorder'] == {'bag_finished': True, 'drops_total': 2,
                                  'drops': {'/fl/samples': 2, '/joint_states': 0}}
    assert timing['dataset']['drops'] == {'late': 3, 'invalid': 1}
    assert timing['dataset']['drops_total'] == 4
    assert timing['messages']['/fl/reference'] == STEPS
    topics = timing['step_topics']
    assert topics['/fl/reference'] == {'count': STEPS, 'first_step': 0, 'last_step': STEPS,
                                       'duplicates': 0, 'missing': 1, 'stride': 1,
                                       'one_per_step': False}
    assert topics['/joint_states']['one_per_step'] and topics['/fl/samples']['one_per_step']
    assert topics['/fl_sim/applied_command']['count'] == 0
    assert not timing['all_one_per_step']


def test_payload_step_recovery(metrics):
    event = metrics['events']['payload_attached']
    level = np.linalg.norm(TRACKING[:6]) * 1e3
    assert event['time_s'] == pytest.approx(ORIGIN + 1.5) and event['step'] == ATTACH
    assert event['pre_rms_mrad'] == pytest.approx(level, rel=1e-9)
    assert event['peak_mrad'] == pytest.approx(5 * level, rel=1e-9)
    assert event['threshold_mrad'] == pytest.approx(2 * level, rel=1e-9)
    # the 0.5 s trailing window holds d spike steps: 25 d + 500 − d ≤ 4 · 500 ⇔ d ≤ 62,
    # i.e. from step ATTACH + SPIKE + 500 − 63 = 2137 on
    assert event['recovery_time_s'] == pytest.approx(0.637)
    assert event['recovered_within_5s'] and event['observed_after_s'] == pytest.approx(1.5)


def test_given_events_and_a_truncated_bag_without_payload(tmp_path):
    run = load_run(write_run(tmp_path / 'killed.mcap', steps=400, attach=10**9, finish=False))
    metrics = analyze(run)
    assert metrics['events'] == {} and metrics['window']['last_s'] == pytest.approx(0.4)
    assert metrics['timing']['recorder'] == {'bag_finished': False, 'drops': None,
                                             'drops_total': None}
    pushed = analyze(run, events={'push': ORIGIN + 0.1})['events']['push']
    assert pushed['recovery_time_s'] == 0.0 and pushed['peak_mrad'] == pytest.approx(
        np.linalg.norm(TRACKING[:6]) * 1e3)
    with pytest.raises(ValueError, match='positive'):
        analyze(run, last_seconds=0.0)


def test_main_writes_metrics_and_figures(tmp_path, capsys):
    bag = write_run(tmp_path / 'short.mcap', steps=300, attach=150)
    assert main([str(bag), '--last', '0.1', '--label', 'synthetic']) == 0
    out = tmp_path / 'short_analysis'
    document = json.loads((out / 'metrics.json').read_text())
    assert document['label'] == 'synthetic' and document['window']['last_s'] == 0.1
    assert document == {'label': 'synthetic', **analyze(load_run(bag), 0.1)}
    names = ['joint_errors.png', 'cartesian.png', 'acceleration.png', 'compensation.png',
             'gramian.png']
    for name in names:
        data = (out / name).read_bytes()
        assert data.startswith(b'\x89PNG\r\n\x1a\n') and len(data) > 10_000
    text = capsys.readouterr().out
    assert 'synthetic: 0.3 s simulated' in text and str(out / 'gramian.png') in text
    assert 'payload_attached at 100.150 s' in text
    assert main([str(bag), '--out', str(tmp_path / 'json'), '--json-only']) == 0
    assert [path.name for path in (tmp_path / 'json').iterdir()] == ['metrics.json']


def test_unreadable_bags_and_bad_requests_exit_2(tmp_path, capsys):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not a bag at all' * 100)
    assert main([str(junk)]) == 2
    assert 'not an MCAP file' in capsys.readouterr().err
    assert main([str(tmp_path / 'missing.mcap')]) == 2
    assert 'missing.mcap' in capsys.readouterr().err
    partial = tmp_path / 'partial.mcap'
    with BagWriter(partial) as bag:
        channel = bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        bag.write(channel, WALL_START, serialize_message(stamped(JointState(name=JOINTS), 0)))
    assert main([str(partial)]) == 2
    assert 'no topic /fl/reference' in capsys.readouterr().err
    bag = write_run(tmp_path / 'run.mcap', steps=50)
    assert main([str(bag), '--last', '-1']) == 2
    assert 'positive' in capsys.readouterr().err
    assert not (tmp_path / 'run_analysis').exists()


def test_the_samples_cover_every_step_the_learner_learns_from():
    """The dataset makes the samples of every stride-th step only: their grid is that stride's."""
    from fl_sim.recorded_run import _coverage
    every_fourth = _coverage(np.array([0, 4, 8, 12]), strided=True)
    assert (every_fourth.stride, every_fourth.missing, every_fourth.one_per_step) == (4, 0, True)
    gap = _coverage(np.array([0, 4, 12, 12]), strided=True)
    assert (gap.missing, gap.duplicates, gap.one_per_step) == (1, 1, False)
