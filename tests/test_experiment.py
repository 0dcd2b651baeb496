"""scripts/experiment end to end (issue 7): each scenario runs as the whole graph, is recorded,
analysed from its bag alone, and the report states every target."""

import contextlib
import io
import json

import pytest

from fl_sim import experiment
from fl_sim.bag import read_info

pytestmark = pytest.mark.ros

SCENARIOS = ('nominal', 'payload')
SECONDS = 1.0
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def run(module_domain, tmp_path_factory):
    out = tmp_path_factory.mktemp('experiment') / 'run'
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        code = experiment.main(['--scenarios', *SCENARIOS, '--duration', str(SECONDS),
                                '--last', '0.5', '--out', str(out)])
    assert code == 0, errors.getvalue()[-2000:]
    return out, json.loads((out / 'metrics.json').read_text())


def test_every_scenario_has_a_finished_bag_with_every_step_and_nothing_lost(run):
    out, metrics = run
    assert list(metrics) == list(SCENARIOS)
    for name, m in metrics.items():
        assert read_info(out / f'{name}.mcap').finished
        timing = m['timing']
        assert timing['steps'] == round(SECONDS * 1000)
        assert timing['plant']['commands_late'] == 0
        assert sum(timing['recorder']['drops'].values()) == 0
        assert m['graph']['pingpong_round_trips_per_s'] > 0.0
        rtf = m['graph']['real_time_factor']
        assert 0.0 < rtf == pytest.approx(timing['real_time_factor'], rel=0.2)


def test_the_payload_step_is_found_in_the_bag_where_the_scenario_put_it(run):
    _, metrics = run
    event = metrics['payload']['events']['payload_attached']
    assert event['time_s'] == pytest.approx(0.6 * SECONDS, abs=1e-3)
    assert event['peak_mrad'] > event['pre_rms_mrad']
    assert metrics['nominal']['events'] == {}


def test_figures_are_png_files(run):
    out, metrics = run
    for m in metrics.values():
        assert len(m['figures']) == 5
        for figure in m['figures']:
            assert (out / figure).read_bytes().startswith(PNG_SIGNATURE)


def test_the_report_states_every_target_and_which_were_not_run(run):
    out, _ = run
    report = (out / 'report.md').read_text()
    rows = {line.split('|')[1].strip(): line.rstrip('|').split('|')[-1].strip()
            for line in report.splitlines() if line.startswith('| ') and line.count('|') == 5}
    assert rows['tracking, gp vs nominal (last window)'] == 'not run'
    assert rows['GP compensation error (last window)'] == 'not run'
    assert rows['late or dropped messages (lockstep)'] == 'met'
    assert rows['payload recovery'] in ('met', '**missed**')
    assert rows['lockstep real-time factor, full graph with recording'] in ('met', '**missed**')
    for name in SCENARIOS:
        assert f'figures/{name}/joint_errors.png' in report


def test_a_failed_scenario_stops_the_job_and_the_finished_ones_are_still_reported(
        module_domain, tmp_path, monkeypatch):
    table = experiment.scenarios(SECONDS)
    broken = experiment.Scenario('broken', 'a plant that refuses its configuration', 'none',
                                 {'plant': {'deviation': 5.0}})   # the range is [0, 0.9]
    monkeypatch.setattr(experiment, 'scenarios', lambda duration: {**table, 'broken': broken})
    out = tmp_path / 'run'
    code = experiment.main(['--scenarios', 'nominal', 'broken', 'gp', '--quick', '--duration',
                            str(SECONDS), '--out', str(out)])
    assert code == 1
    assert list(json.loads((out / 'metrics.json').read_text())) == ['nominal']
    assert not (out / 'gp.mcap').exists()   # nothing after the failure ran
    report = (out / 'report.md').read_text()
    assert '**The run stopped: scenario broken failed: plant' in report
    assert '| late or dropped messages (lockstep) | 0 | 0 late, 0 dropped | met |' in report


def test_a_directory_that_holds_a_run_is_refused_before_anything_starts(tmp_path, capsys):
    (tmp_path / 'nominal.mcap').write_bytes(b'an earlier run')
    with pytest.raises(SystemExit) as exit_info:
        experiment.main(['--quick', '--out', str(tmp_path)])
    assert exit_info.value.code == 2
    assert f'--out {tmp_path} exists and is not an empty directory' in capsys.readouterr().err
    assert [path.name for path in tmp_path.iterdir()] == ['nominal.mcap']
