"""The drive's safety monitor: position stop, velocity and sustained saturation trips; a trip stays
until reset."""

import numpy as np
import pytest

from fl_sim.safety_monitor import SafetyMonitor, SafetySettings

NAMES = ['a', 'b']
CLEAR = np.zeros(2, dtype=bool)


@pytest.fixture
def limits(iiwa):
    return type(iiwa.limits)(np.array([-1.0, -2.0]), np.array([1.0, 2.0]), np.array([1.5, 3.0]),
                             np.array([10.0, 10.0]))


def test_inside_the_limits_nothing_trips(limits):
    monitor = SafetyMonitor(limits, NAMES, 1e-3)
    for k in range(1000):
        assert monitor.check(k * 1e-3, np.array([0.99, -1.99]), np.array([1.5, -3.0]), CLEAR,
                             np.array([k % 2 == 0, False])) is None
    assert not monitor.tripped


def test_a_joint_at_its_stop_trips_and_the_reason_names_it(limits):
    monitor = SafetyMonitor(limits, NAMES, 1e-3)
    reason = monitor.check(0.25, np.array([0.0, 2.0]), np.zeros(2), np.array([False, True]), CLEAR)
    assert reason == ('safety stop at t = 0.250 s: b reached its position limit at q = 2.0000 rad '
                      '(limits [-2.0000, 2.0000])')
    assert monitor.check(0.3, np.zeros(2), np.zeros(2), CLEAR, CLEAR) == reason   # stays
    monitor.reset()
    assert monitor.check(0.4, np.zeros(2), np.zeros(2), CLEAR, CLEAR) is None


def test_a_joint_beyond_its_velocity_bound_trips(limits):
    monitor = SafetyMonitor(limits, NAMES, 1e-3, SafetySettings(velocity_factor=1.2))
    assert monitor.check(0.0, np.zeros(2), np.array([1.79, 0.0]), CLEAR, CLEAR) is None
    assert 'a at 1.810 rad/s, beyond 1.2 x its velocity limit 1.500' in monitor.check(
        0.001, np.zeros(2), np.array([1.81, 0.0]), CLEAR, CLEAR)


def test_saturation_trips_only_when_it_lasts(limits):
    monitor = SafetyMonitor(limits, NAMES, 1e-3, SafetySettings(saturation_time=0.01))
    saturated = np.array([True, False])
    for k in range(9):
        assert monitor.check(k * 1e-3, np.zeros(2), np.zeros(2), CLEAR, saturated) is None
    assert monitor.check(0.009, np.zeros(2), np.zeros(2), CLEAR, CLEAR) is None   # a break
    for k in range(9):
        assert monitor.check(0.01 + k * 1e-3, np.zeros(2), np.zeros(2), CLEAR, saturated) is None
    assert "torque saturated for 0.01 s without a break (now on ['a'])" in monitor.check(
        0.019, np.zeros(2), np.zeros(2), CLEAR, saturated)


@pytest.mark.parametrize('change, message', [
    ({'velocity_factor': 0.0}, 'velocity_factor'), ({'saturation_time': -1.0}, 'saturation_time'),
    ({'velocity_factor': float('nan')}, 'velocity_factor')])
def test_bad_settings_are_refused(change, message):
    with pytest.raises(ValueError, match=message):
        SafetySettings(**change)
