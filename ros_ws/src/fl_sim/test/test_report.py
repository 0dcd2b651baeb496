"""Targets of the experiment report, checked on given metrics (fl_sim.report)."""

import pytest

from fl_learning.transitions import MISSING
from fl_sim.report import (README_BEGIN, README_END, cpu_bound, pingpong_ratio, replace_section,
                           scenarios_wall, targets)


def metrics(rms, relative_error=0.05, rtf=0.5, late=0, recorder_drops=0, dataset=None, event=None,
            graph=None, mode='lockstep', wall=20.0, fresh=1.0, held=0.0):
    return {
        'scenario': {'mode': mode},
        'graph': graph or {},
        'commands': {'fresh_fraction': fresh, 'held_fraction': held, 'age_ms': {'p99': 1.0}},
        'joints': ['j1', 'j2', 'j3'],
        'tracking': {'moving': [True, True, False], 'true': {'last': {'rms_rad': rms}}},
        'compensation': {'last': {'relative_error': relative_error}},
        'events': {} if event is None else {'payload_attached': event},
        'timing': {'real_time_factor': rtf, 'period_s': 0.001, 'plant': {'commands_late': late},
                   'wall_duration_s': wall, 'sim_duration_s': 20.0,
                   'recorder': {'drops_total': recorder_drops},
                   'dataset': {'drops': dataset or {}}},
    }


def by_name(results):
    return {t.name.split(',')[0].split(' (')[0]: t for t in targets(results)}


def test_the_tracking_target_looks_at_the_worst_moving_joint_only():
    results = {'nominal': metrics([1.0, 1.0, 1.0]), 'gp': metrics([0.05, 0.12, 5.0])}
    found = by_name(results)['tracking']
    assert found.met is False and 'worst 12.0 % (j2)' in found.measured
    results['gp'] = metrics([0.05, 0.09, 5.0])
    assert by_name(results)['tracking'].met is True


@pytest.mark.parametrize('error,met', [(0.099, True), (0.101, False)])
def test_compensation_target(error, met):
    assert by_name({'gp': metrics([1, 1, 1], relative_error=error)})['GP compensation error'].met is met


def test_payload_recovery_and_real_time_factor():
    event = {'recovery_time_s': 3.2, 'recovered_within_5s': True}
    found = by_name({'payload': metrics([1, 1, 1], rtf=1.2, event=event)})
    assert found['payload recovery'].met and found['payload recovery'].measured == '3.20 s'
    assert found['lockstep real-time factor'].met


def test_targets_of_scenarios_not_run_are_listed_as_not_run():
    found = by_name({'nominal': metrics([1, 1, 1])})
    assert [t.met for t in found.values()] == [None, None, None, False, True] + [None] * 4 + [True]
    assert found['tracking'].measured == 'needs scenario gp and nominal'
    assert found['payload recovery'].measured == 'needs scenario payload'
    no_step = by_name({'payload': metrics([1, 1, 1])})['payload recovery']
    assert no_step.met is False and no_step.measured == 'no payload step in the bag'


def test_realtime_targets_and_the_lockstep_ones_apart():
    """The realtime scenario has its own targets, its tracking against lockstep nominal FL's;
    its real-time factor and late commands are not the lockstep targets'."""
    results = {'nominal': metrics([1.0, 1.0, 1.0], rtf=1.1),
               'realtime': metrics([0.1, 0.19, 5.0], rtf=0.99, late=40, mode='realtime',
                                   wall=20.1, fresh=0.995, held=0.002)}
    found = by_name(results)
    assert found['lockstep real-time factor'].met and found['late or dropped messages'].met
    assert [found[name].met for name in ('realtime: wall time of the plant\'s steps',
                                         'realtime: steps applying a command that answers a '
                                         'state ≤ 2 ms old', 'realtime: steps held',
                                         'realtime tracking')] == [True] * 4
    assert 'worst 19.0 % (j2)' in found['realtime tracking'].measured
    for change, name in (({'wall': 20.3}, 'realtime: wall time of the plant\'s steps'),
                         ({'fresh': 0.98}, 'realtime: steps applying a command that answers a '
                                           'state ≤ 2 ms old'),
                         ({'held': 0.02}, 'realtime: steps held'),
                         ({'rms': [0.1, 0.21, 5.0]}, 'realtime tracking')):
        options = {'rms': [0.1, 0.19, 5.0], 'mode': 'realtime', **change}
        assert by_name({**results, 'realtime': metrics(**options)})[name].met is False


def test_the_real_time_factor_is_put_against_the_ping_pong_ceiling_and_the_cpu_bound():
    graph = {'cores': 2, 'cpu_s_per_sim_s': {'a': 1.5, 'b': 3.5}, 'pingpong_round_trips_per_s': 1250.0}
    slow = metrics([1, 1, 1], rtf=0.3, graph=graph)
    assert pingpong_ratio(slow) == pytest.approx(0.24) and cpu_bound(slow) == pytest.approx(0.4)
    found = by_name({'nominal': metrics([1, 1, 1], rtf=0.45), 'gp': slow})['lockstep real-time factor']
    assert found.met is False
    assert found.measured.startswith('0.30 (slowest scenario, gp); 0.24× the ping-pong ceiling')
    assert '5.0 CPU s per sim s, which bounds it at 0.40 on 2 cores' in found.measured
    assert pingpong_ratio(metrics([1, 1, 1])) is None and cpu_bound(metrics([1, 1, 1])) is None


def test_the_wall_time_is_the_scenarios_own_with_what_they_measured_around_the_graph():
    results = {'a': metrics([1, 1, 1], graph={'wall_s': 40.0, 'scenario_wall_s': 55.0}),
               'b': metrics([1, 1, 1], graph={'wall_s': 30.0})}   # recorded before scenario_wall_s
    assert scenarios_wall(results) == 85.0


def test_unusable_samples_are_not_drops_but_missing_steps_and_recorder_losses_are():
    clean = metrics([1, 1, 1], dataset={'torque saturated over the step': 42})
    assert by_name({'gp': clean})['late or dropped messages'].met
    lossy = metrics([1, 1, 1], recorder_drops=2,
                    dataset={MISSING: 3})
    assert by_name({'gp': lossy})['late or dropped messages'].measured == '0 late, 5 dropped'


def test_the_readme_section_is_replaced_between_its_markers_only():
    text = f'intro\n{README_BEGIN}\nold\n{README_END}\noutro\n'
    new = replace_section(text, f'{README_BEGIN}\nnew\n{README_END}')
    assert new == f'intro\n{README_BEGIN}\nnew\n{README_END}\noutro\n'
    assert replace_section('plain\n', 'S') == 'plain\n\nS\n'


def test_a_safety_stop_is_a_missed_target_listed_with_its_reason():
    stopped = metrics([1, 1, 1])
    stopped.setdefault('graph', {})['safety_stop'] = 'safety stop at t = 1.234 s: j1 at 2 rad/s'
    found = by_name({'nominal': metrics([1, 1, 1]), 'gp': stopped})['safety stops']
    assert found.met is False
    assert found.measured == 'gp: safety stop at t = 1.234 s: j1 at 2 rad/s'
