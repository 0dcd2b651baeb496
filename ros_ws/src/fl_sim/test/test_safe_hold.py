"""The safe hold command (fl_sim.safe_hold): nominal gravity, braking with the nominal inertia,
within the limits; stable on the sampled arm."""

import numpy as np
import pytest

from fl_sim.plant import Plant, PlantConfig
from fl_sim.safe_hold import hold_torque


def test_a_resting_arm_gets_the_nominal_gravity_torque(iiwa):
    q = np.array([0.3, 0.8, -0.2, -1.2, 0.4, 0.6, 0.0])
    gravity = iiwa.inverse_dynamics(q, np.zeros(7), np.zeros(7))
    assert np.abs(gravity).max() > 1.0   # the pose loads the arm
    np.testing.assert_array_equal(hold_torque(iiwa, q, np.zeros(7), 0.05), gravity)


def test_a_moving_arm_is_braked_and_the_torque_stays_within_the_effort_limits(iiwa):
    q, qd = np.zeros(7), np.array([0.1, -0.2, 0.0, 0.3, 0.0, 0.0, 0.5])
    gravity = iiwa.inverse_dynamics(q, np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(hold_torque(iiwa, q, qd, 0.05),
                               gravity - iiwa.mass_matrix(q) @ qd / 0.05, atol=1e-12)
    fast = hold_torque(iiwa, q, np.full(7, 1e3), 0.05)
    effort = iiwa.limits.effort
    assert (np.abs(fast) <= effort).all() and (np.abs(fast) == effort).any()
    with pytest.raises(ValueError, match='braking_time'):
        hold_torque(iiwa, q, qd, 0.0)


def test_held_at_1_khz_the_perturbed_arm_is_braked_on_every_joint(iiwa):
    """The true arm 20 % off the nominal one, with friction, moving on every joint: the hold,
    sampled once per period, brakes it (the joint damper it replaced went unstable on the wrist
    within 10 ms); what is left is the drift t_b M⁻¹ (g − ĝ) of the gravity the nominal model
    misses."""
    q0 = np.array([-0.7, 0.17, -0.7, -1.57, -0.79, -0.09, 0.0])
    plant = Plant(iiwa, PlantConfig(initial_q=q0, initial_qd=np.full(7, 0.5), seed=3))
    speeds = []
    for _ in range(500):
        q, qd = plant.measure()
        plant.step(hold_torque(iiwa, q, qd, 0.05))
        speeds.append(np.abs(plant.qd).max())
    assert max(speeds) < 0.6 and max(speeds[100:]) < 0.35   # braked within 0.1 s, no growth
    assert np.abs(plant.q - q0).max() < 0.2
