"""Joint friction: shape (viscous + Coulomb + Stribeck), dissipativity, defaults, and integrability."""

import numpy as np
import pytest

from fl_sim.friction import SMOOTHING_VELOCITY, FrictionParameters, friction_into, friction_torque
from fl_sim.plant import RK4_STABILITY_TARGET, RK4_SUBSTEPS, Plant, PlantConfig


@pytest.fixture(scope='module')
def params(iiwa):
    return FrictionParameters.from_model(iiwa)


def test_defaults_come_from_the_urdf_dynamics_tags(iiwa, ur5, params):
    np.testing.assert_array_equal(params.viscous, iiwa.model.damping)
    np.testing.assert_array_equal(params.coulomb, iiwa.model.friction)
    np.testing.assert_allclose(params.static, 1.5 * params.coulomb)
    assert (params.coulomb > 0).all() and (params.viscous > 0).all()
    np.testing.assert_array_equal(friction_torque(FrictionParameters.from_model(ur5), np.ones(6)), 0)


def test_friction_is_the_documented_formula_for_any_batch_shape(params):
    velocities = np.random.default_rng(0).uniform(-1, 1, (3, 5, 7))
    level = params.coulomb + (params.static - params.coulomb) * np.exp(-(velocities / params.stribeck_velocity)**2)
    expected = params.viscous * velocities + level * np.tanh(velocities / params.smoothing_velocity)
    torque = friction_torque(params, velocities)
    assert torque.shape == velocities.shape
    np.testing.assert_allclose(torque, expected, rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(friction_torque(params, velocities[1, 2]), torque[1, 2])
    # To the bit the NumPy expression the simulated runs (and the README's studies) were made with.
    excess, decay = params.static - params.coulomb, -1.0 / params.stribeck_velocity**2
    level = params.coulomb + excess * np.exp(velocities * velocities * decay)
    np.testing.assert_array_equal(
        torque, params.viscous * velocities + level * np.tanh(velocities * (1.0 / params.smoothing_velocity)))


def test_the_compiled_friction_of_the_plant_step_equals_it_to_round_off(params):
    """friction_into (numba's tanh, inside the compiled plant step) against friction_torque."""
    velocities = np.concatenate([np.random.default_rng(1).uniform(-1, 1, (2000, 7)), np.zeros((1, 7))])
    expected = friction_torque(params, velocities)
    compiled = np.empty_like(velocities)
    for row, qd in zip(compiled, velocities):
        friction_into(params.coefficients, qd, row)
    np.testing.assert_allclose(compiled, expected, rtol=1e-15, atol=0)
    print(f'bit-equal in {np.mean(compiled == expected):.1%} of {expected.size} torques')


def test_friction_is_odd_and_only_dissipates(params):
    velocities = np.linspace(-3, 3, 6001)[:, None] * np.ones(7)
    torque = friction_torque(params, velocities)
    np.testing.assert_allclose(friction_torque(params, -velocities), -torque, rtol=0, atol=1e-15)
    assert (torque * velocities >= 0).all()


def test_high_speed_friction_is_viscous_plus_coulomb(params):
    speed = np.full(7, 2.0)  # 10 Stribeck velocities: the Stribeck excess has decayed (e^-100)
    np.testing.assert_allclose(friction_torque(params, speed), params.viscous * speed + params.coulomb, rtol=1e-12)


def test_stribeck_hump_exceeds_the_coulomb_level_at_low_speed(params):
    speed = np.linspace(1e-4, 0.3, 3000)[:, None] * np.ones(7)
    dry = friction_torque(params, speed) - params.viscous * speed
    assert (dry.max(axis=0) > 1.3 * params.coulomb).all()      # breakaway ≈ 1.5 τ_c near v ≈ 2 v_ε
    assert (dry.max(axis=0) <= params.static).all()
    peak = speed[dry.argmax(axis=0), 0]
    assert ((peak > SMOOTHING_VELOCITY) & (peak < 0.2)).all()


def test_slope_at_rest_is_finite_and_as_documented(params):
    step = 1e-7
    slope = (friction_torque(params, np.full(7, step)) - friction_torque(params, np.full(7, -step))) / (2 * step)
    np.testing.assert_allclose(slope, params.viscous + params.static / params.smoothing_velocity, rtol=1e-6)


def test_rk4_substeps_keep_the_friction_within_the_stability_limit(iiwa, params):
    """Eigenvalues of M⁻¹ ∂τ_f/∂q̇ at rest, times the sub-step the plant picks there, stay below
    the RK4 target 2.0 (limit 2.78) everywhere, q = 0 (axes 1, 3, 5, 7 aligned) included."""
    slope = np.diag(params.viscous + params.static / params.smoothing_velocity)
    rng = np.random.default_rng(0)
    largest, most = 0.0, 0
    for seed in range(3):
        plant = Plant(iiwa, PlantConfig(seed=seed))
        for q in [np.zeros(7)] + list(rng.uniform(iiwa.limits.position_lower, iiwa.limits.position_upper, (300, 7))):
            plant.q = q
            substeps = plant.substeps(plant.true_model)
            eigenvalue = np.linalg.eigvals(np.linalg.solve(plant.true_model.mass_matrix(q), slope)).real.max()
            largest = max(largest, eigenvalue * plant.config.period / substeps)
            most = max(most, substeps)
    print(f'largest h|lambda| = {largest:.2f} with up to {most} sub-steps')
    assert largest <= RK4_STABILITY_TARGET + 1e-9
    assert most > RK4_SUBSTEPS  # the aligned configuration does need more than the minimum


def test_adaptive_substeps_match_a_fine_rk4_at_the_stiffest_configuration(iiwa):
    """Slow motion at q = 0 (friction in its stiff band, more than the minimum sub-steps): the
    plant's state after 0.3 s equals a 64-sub-step RK4's to 1e-9 rad and rad/s."""
    start = dict(initial_q=np.zeros(7), initial_qd=np.array([1e-3, 0, -1e-3, 0, 1e-3, 0, -1e-3]))
    plant, fine = Plant(iiwa, PlantConfig(**start)), Plant(iiwa, PlantConfig(substeps=64, **start))
    used = [plant.step(np.zeros(7)).substeps for _ in range(300)]
    for _ in range(300):
        fine.step(np.zeros(7))
    assert max(used) > RK4_SUBSTEPS
    np.testing.assert_allclose(plant.q, fine.q, atol=1e-9)
    np.testing.assert_allclose(plant.qd, fine.qd, atol=1e-9)


@pytest.mark.parametrize('change, message', [
    (dict(static=np.zeros(7)), 'must be >= coulomb'),
    (dict(viscous=-np.ones(7)), 'viscous must be >= 0'),
    (dict(smoothing_velocity=np.zeros(7)), 'must be > 0 rad/s'),
    (dict(coulomb=np.ones(6)), r'coulomb must have shape \(7,\)'),
    (dict(viscous=np.ones((7, 1))), '1-D array'),
])
def test_bad_parameters_are_rejected(params, change, message):
    values = dict(viscous=params.viscous, coulomb=params.coulomb, static=params.static,
                  stribeck_velocity=params.stribeck_velocity, smoothing_velocity=params.smoothing_velocity)
    values.update(change)
    with pytest.raises(ValueError, match=message):
        FrictionParameters(**values)
