"""The FL law's output check (fl_learning.controller): nothing non-finite or beyond the bound is
ever sent; the step says what it sent instead."""

import numpy as np
import pytest

from fl_learning.controller import CompensatedFL
from fl_learning.robot_model import RobotModel


class Constant:
    """A compensator that predicts ``value`` everywhere."""

    def __init__(self, value: np.ndarray) -> None:
        self.value = value

    def predict(self, q, qd, qdd):
        return self.value.copy()


@pytest.fixture
def arm(ur5_urdf):
    return RobotModel.from_urdf_string(ur5_urdf)


def law(arm, compensation):
    bound = 10 * arm.limits.effort
    return CompensatedFL(arm, Constant(np.asarray(compensation, dtype=float)), bound)


def test_a_bounded_compensation_is_sent_as_computed(arm):
    q, qd, qdd = np.full(6, 0.3), np.full(6, 0.1), np.ones(6)
    step = law(arm, np.full(6, 2.0)).command(q, qd, qdd)
    assert step.fallback == ''
    np.testing.assert_allclose(step.torque.tau, arm.inverse_dynamics(q, qd, qdd) + 2.0)


@pytest.mark.parametrize('value, why', [(np.nan, 'non-finite compensation'),
                                        (1e200, 'with the compensation: sent without it')])
def test_an_absurd_compensation_is_dropped_and_nominal_fl_sent(arm, value, why):
    q, qd, qdd = np.full(6, 0.3), np.full(6, 0.1), np.ones(6)
    step = law(arm, np.full(6, value)).command(q, qd, qdd)
    assert why in step.fallback
    np.testing.assert_array_equal(step.compensation, 0.0)
    np.testing.assert_allclose(step.torque.tau, arm.inverse_dynamics(q, qd, qdd))


def test_an_absurd_plan_gets_the_nominal_gravity_torque_within_the_limits(arm):
    q = np.full(6, 0.3)
    step = law(arm, np.zeros(6)).command(q, np.zeros(6), np.full(6, 1e9))
    assert step.fallback.endswith('in nominal FL: sent the nominal gravity torque')
    effort = arm.limits.effort
    np.testing.assert_allclose(step.torque.tau, np.clip(
        arm.inverse_dynamics(q, np.zeros(6), np.zeros(6)), -effort, effort))


def test_without_a_bound_the_law_is_unchecked(arm):
    step = CompensatedFL(arm, Constant(np.full(6, 1e200))).command(np.zeros(6), np.zeros(6),
                                                                    np.zeros(6))
    assert step.fallback == '' and step.torque.tau[0] > 1e199
