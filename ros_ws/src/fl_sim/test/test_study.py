"""The multi-seed study of learning settings (fl_sim.study) and the experiment's exact-GP stride."""

import json
import math

import numpy as np
import pytest

from fl_learning.settings import LearningSettings
from fl_sim.encoder import EncoderNoise
from fl_sim.experiment import EXACT_CAPACITY, exact_stride
from fl_sim.payload import FLANGE_COM, Payload
from fl_sim.report import replace_section
from fl_sim.study import (ORACLE, README_BEGIN, README_END, parse_variant, readme_section,
                          section_markers, study)


def test_a_variant_is_the_default_settings_with_typed_fields_changed():
    name, settings = parse_variant(['coarse', 'stride=10', 'fit_apply_delay=1.5', 'gp=exact'])
    assert name == 'coarse'
    assert settings == LearningSettings(stride=10, fit_apply_delay=1.5, gp='exact')
    assert parse_variant(['default']) == ('default', LearningSettings())
    assert parse_variant(['x', 'hand_over=true'])[1].hand_over
    assert not parse_variant(['x', 'hand_over=False'])[1].hand_over


@pytest.mark.parametrize('words', [[], ['x', 'no_such_field=1'], ['x', 'stride'], ['x', 'stride=a'],
                                   ['x', 'hand_over=1'], ['nominal']])
def test_a_malformed_variant_is_refused(words):
    with pytest.raises(ValueError):
        parse_variant(words)


def test_nominal_fl_as_a_variant_has_ratio_one_on_every_moving_joint_of_every_seed():
    table = study({'plain': LearningSettings(gp='none')}, seeds=[0, 1], duration=0.2, last=0.1,
                  jobs=2)
    entry = table['variants']['plain']
    for seed in (0, 1):
        assert entry['seeds'][str(seed)]['ratios'] == [1.0] * 6    # joint 7 rests: not counted
        assert math.isnan(entry['seeds'][str(seed)]['compensation_error'])
    assert table['nominal_rms_mrad']['0'] != table['nominal_rms_mrad']['1']   # two different arms
    assert entry['worst_max'] == 1.0 and entry['seeds_within_10_percent'] == 0
    table['command'] = 'scripts/fl_study --seeds 0 1'
    section = readme_section(json.loads(json.dumps(table)))    # as --render reads it
    assert '| plain | 1 (j1) | 1 (j1) | 1 | 1 | 0/2 | nan % |' in section
    assert '| plain | 1 | 1 | 1 | 1 | 1 | 1 |' in section     # median ρ of joints 1-6
    readme = f'# R\n{README_BEGIN}\nold\n{README_END}\n## After\n'
    assert replace_section(readme, section, README_BEGIN, README_END) == f'# R\n{section}\n## After\n'


def test_the_oracle_variant_compensates_exactly():
    table = study({ORACLE: LearningSettings(gp='none')}, seeds=[0], duration=0.2, last=0.1, jobs=1)
    assert table['variants'][ORACLE]['seeds']['0']['compensation_error'] < 1e-9


def test_the_exact_gp_spreads_its_capacity_over_the_run_with_at_least_the_controller_stride():
    assert exact_stride(20.0) == math.ceil(20.0 * 1000 / EXACT_CAPACITY) == 20
    assert exact_stride(21.0) == 21
    assert exact_stride(3.0) == LearningSettings().stride


def test_encoder_noise_reaches_the_runs_and_the_section_names_it():
    noise = EncoderNoise(1e-5, 1e-3)
    noisy, clean = (study({ORACLE: LearningSettings(gp='none')}, seeds=[0], duration=0.2, last=0.1,
                          jobs=1, encoder_noise=encoder_noise) for encoder_noise in (noise, None))
    assert noisy['encoder_noise'] == [1e-5, 1e-3] and clean['encoder_noise'] is None
    assert noisy['nominal_rms_mrad']['0'] != clean['nominal_rms_mrad']['0']
    noisy['command'] = 'scripts/fl_study --seeds 0 --encoder-noise 1e-05 0.001'
    section = readme_section(noisy)
    assert 'encoder noise σ_q = 1e-05 rad, σ_q̇ = 0.001 rad/s;' in section
    assert section.startswith('<!-- study-noise:begin') and section.endswith('<!-- study-noise:end -->')
    readme = f'{README_BEGIN}\nclean\n{README_END}\n'
    assert replace_section(readme, section, *section_markers(noisy)) == f'{readme}\n{section}\n'


def test_a_payload_reaches_the_runs_and_its_recovery_the_section():
    """Nominal FL never learns the payload: its error stays above twice the level before the step,
    so the arm does not recover; the section names the payload and tabulates the recovery."""
    payload = Payload(2.0, np.array(FLANGE_COM), attach_time=0.2)
    loaded, clean = (study({'plain': LearningSettings(gp='none')}, seeds=[0], duration=0.4,
                           last=0.1, jobs=1, payload=load) for load in (payload, None))
    assert loaded['payload'] == [2.0, 0.2] and clean['payload'] is None
    assert loaded['nominal_rms_mrad']['0'] != clean['nominal_rms_mrad']['0']
    entry = loaded['variants']['plain']
    assert entry['seeds']['0']['recovery_s'] is None and entry['recovered_in_time'] == 0
    assert 'recovery_s' not in clean['variants']['plain']['seeds']['0']
    loaded['command'] = 'scripts/fl_study --seeds 0 --payload 2 --payload-at 0.2'
    section = readme_section(loaded)
    assert section.startswith('<!-- study-payload:begin') and 'a 2 kg payload attached at 0.2 s;' in section
    assert '| plain | never | 0/1 |' in section
