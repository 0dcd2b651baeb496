"""ZOH integrators: exactness, RK4 order, energy conservation and dissipation of the falling arm."""

import numpy as np
import pinocchio as pin
import pytest

from fl_learning.double_integrator import step
from fl_learning.robot_model import RobotModel
from fl_sim.chain_dynamics import SerialChain
from fl_sim.friction import FrictionParameters, friction_torque
from fl_sim.integrators import CHAIN_ROWS, rk4, rk4_chain, zoh_exact, zoh_exact_chain
from fl_sim.plant import Plant, PlantConfig

T = 1e-3
POSE = np.array([0.3, 1.2, -0.4, -1.0, 0.5, 0.8, 0.2])  # arm leaning out: falls and swings hard


def pendulum(q, qd):
    return -9.81 * np.sin(q)


def test_zoh_exact_holds_the_start_acceleration():
    q, qd = np.array([0.3, -1.0]), np.array([2.0, 0.5])
    q_next, qd_next, qdd = zoh_exact(pendulum, q, qd, T)
    np.testing.assert_array_equal(qdd, pendulum(q, qd))
    expected = step(q, qd, pendulum(q, qd), T)
    np.testing.assert_array_equal(q_next, expected[0])
    np.testing.assert_array_equal(qd_next, expected[1])


def test_both_integrators_are_exact_for_constant_acceleration():
    def constant(q, qd):
        return np.array([3.0, -7.0])
    q, qd = np.array([0.1, 0.2]), np.array([-1.0, 4.0])
    for integrate in (zoh_exact, rk4):
        q_next, qd_next, qdd = integrate(constant, q, qd, T, 7)
        np.testing.assert_allclose(q_next, q + T * qd + 0.5 * T**2 * constant(q, qd), rtol=1e-14)
        np.testing.assert_allclose(qd_next, qd + T * constant(q, qd), rtol=1e-14)
        np.testing.assert_array_equal(qdd, constant(q, qd))


def test_rk4_is_fourth_order():
    """Halving the sub-step divides the global error by 2⁴ (one second of a swinging pendulum)."""
    q, qd = np.array([1.0]), np.array([0.0])
    reference = rk4(pendulum, q, qd, 1.0, 4096)[0]
    errors = [abs(rk4(pendulum, q, qd, 1.0, s)[0] - reference)[0] for s in (32, 64, 128)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 4.0, atol=0.3)


@pytest.mark.parametrize('friction_enabled', [True, False])
def test_the_compiled_integrators_of_the_arm_equal_the_python_ones(iiwa, friction_enabled):
    """rk4_chain / zoh_exact_chain against rk4 / zoh_exact of pin.aba(q, q̇, τ − τ_f(q̇))."""
    params = FrictionParameters.from_model(iiwa) if friction_enabled else None
    chain, tau = SerialChain.from_model(iiwa.model), np.array([5.0, 60.0, 2.0, -20.0, 1.0, 0.5, 0.1])

    def acceleration(q, qd):
        friction = 0.0 if params is None else friction_torque(params, qd)
        return pin.aba(iiwa.model, iiwa.data, q, qd, tau - friction).copy()

    coefficients = None if params is None else params.coefficients
    for substeps in (1, 4, 9):
        out = np.empty((CHAIN_ROWS, 7))
        rk4_chain(chain.joints, chain.gravity, coefficients, tau, POSE, 0.1 * POSE, T, substeps, out)
        for got, expected in zip(out, rk4(acceleration, POSE, 0.1 * POSE, T, substeps)):
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    zoh_exact_chain(chain.joints, chain.gravity, coefficients, tau, POSE, 0.1 * POSE, T, out)
    for got, expected in zip(out, zoh_exact(acceleration, POSE, 0.1 * POSE, T)):
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    friction = np.zeros(7) if params is None else friction_torque(params, 0.1 * POSE)
    np.testing.assert_allclose(out[3], friction, rtol=1e-15, atol=0)


def energy(model, q, qd):
    return model.kinetic_energy(q, qd) + model.potential_energy(q)


def without_stops(arm):
    """``arm`` with position limits too far away to reach: the free fall never hits a stop."""
    model = pin.Model(arm.model)
    model.lowerPositionLimit[:], model.upperPositionLimit[:] = -1e9, 1e9
    return RobotModel(model)


def free_fall_energy(iiwa, friction_enabled, seconds=10.0, stops=False):
    arm = iiwa if stops else without_stops(iiwa)
    plant = Plant(arm, PlantConfig(friction_enabled=friction_enabled, initial_q=POSE))
    model, zero = plant.true_model, np.zeros(7)
    energies, kinetic = [energy(model, plant.q, plant.qd)], [0.0]
    for _ in range(round(seconds / plant.config.period)):
        plant.step(zero)
        energies.append(energy(model, plant.q, plant.qd))
        kinetic.append(model.kinetic_energy(plant.q, plant.qd))
    return np.array(energies), np.array(kinetic)


def test_rk4_conserves_the_energy_of_the_freely_falling_arm(iiwa):
    """Friction off, τ = 0, 10 s: |E(t) − E(0)| ≤ 1e-6 relative (to E(0) and to the peak kinetic energy)."""
    energies, kinetic = free_fall_energy(iiwa, friction_enabled=False)
    drift = np.abs(energies - energies[0]).max()
    print(f'free fall, 10 s, rk4 x{PlantConfig().substeps}: E(0) = {energies[0]:.3f} J, peak kinetic '
          f'{kinetic.max():.3f} J, max |E - E(0)| = {drift:.3e} J = {drift / energies[0]:.2e} relative')
    assert kinetic.max() > 0.5 * energies[0]  # the arm really falls and swings
    assert drift <= 1e-6 * abs(energies[0])
    assert drift <= 1e-6 * kinetic.max()


def test_with_friction_energy_never_increases(iiwa):
    energies, _ = free_fall_energy(iiwa, friction_enabled=True)
    increase = np.diff(energies)
    print(f'free fall with friction, 10 s: E {energies[0]:.3f} -> {energies[-1]:.3f} J, '
          f'largest one-step change {increase.max():.3e} J')
    assert increase.max() <= 1e-12 * abs(energies[0])
    assert energies[-1] < energies[0] - 1.0


def test_the_stops_take_energy_and_never_give_any(iiwa):
    """The same fall on the iiwa's own limits: joints hit their stops (inelastic impacts). What
    a step may gain is the potential energy of putting a joint back onto its stop from where
    the step's integration took it, less than a step's travel."""
    energies, _ = free_fall_energy(iiwa, friction_enabled=False, seconds=3.0, stops=True)
    assert np.diff(energies).max() <= 1e-5 * abs(energies[0])
    assert energies[-1] < energies[0] - 1.0
