"""The safe hold command (fl_sim.safe_hold): nominal gravity minus damping, within the limits."""

import numpy as np

from fl_sim.safe_hold import hold_torque


def test_a_resting_arm_gets_the_nominal_gravity_torque(iiwa):
    q = np.array([0.3, 0.8, -0.2, -1.2, 0.4, 0.6, 0.0])
    gravity = iiwa.inverse_dynamics(q, np.zeros(7), np.zeros(7))
    assert np.abs(gravity).max() > 1.0   # the pose loads the arm
    np.testing.assert_array_equal(hold_torque(iiwa, q, np.zeros(7), 5.0), gravity)


def test_a_moving_arm_is_damped_and_the_torque_stays_within_the_effort_limits(iiwa):
    q, qd = np.zeros(7), np.array([0.1, -0.2, 0.0, 0.3, 0.0, 0.0, 0.5])
    gravity = iiwa.inverse_dynamics(q, np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(hold_torque(iiwa, q, qd, 5.0), gravity - 5.0 * qd, atol=1e-12)
    fast = hold_torque(iiwa, q, np.full(7, 1e3), 5.0)
    np.testing.assert_array_equal(fast, -iiwa.limits.effort)
