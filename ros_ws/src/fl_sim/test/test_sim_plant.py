"""Plant: saturation, ground truth, encoder, payload, determinism, bad input, hard stops, brakes,
another arm."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from fl_sim.encoder import EncoderNoise, PositionEncoder
from fl_sim.friction import friction_torque
from fl_sim.payload import Payload, with_payload
from fl_sim.plant import Plant, PlantConfig

Q0 = np.array([0.2, 0.7, -0.3, -1.1, 0.4, 0.9, 0.1])
QD0 = np.array([0.3, -0.2, 0.5, 0.4, -0.6, 0.2, 0.0])


def test_commands_beyond_the_effort_limits_are_saturated(iiwa):
    plant = Plant(iiwa, PlantConfig(initial_q=Q0))
    command = np.array([200.0, -180.0, 50.0, 0.0, -111.0, 39.0, 41.0])
    result = plant.step(command)
    np.testing.assert_array_equal(result.tau_applied, [176, -176, 50, 0, -110, 39, 40])
    np.testing.assert_array_equal(result.saturated, [True, True, False, False, True, False, True])


@pytest.mark.parametrize('integrator', ['rk4', 'zoh_exact'])
def test_ground_truth_of_a_step(iiwa, integrator):
    plant = Plant(iiwa, PlantConfig(integrator=integrator, initial_q=Q0, initial_qd=QD0))
    tau = np.array([5.0, 60.0, 2.0, -20.0, 1.0, 0.5, 0.1])
    q, qd = plant.q.copy(), plant.qd.copy()
    result = plant.step(tau)
    true, friction = plant.true_model, friction_torque(plant.friction, qd)
    np.testing.assert_array_equal(result.position, q)
    np.testing.assert_array_equal(result.velocity, qd)
    np.testing.assert_allclose(result.friction_torque, friction, rtol=1e-15)
    qdd = true.forward_dynamics(q, qd, tau - friction)
    np.testing.assert_allclose(result.qdd_start, qdd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(result.qdd_mean, (plant.qd - qd) / 1e-3, rtol=1e-15)
    mismatch = ((true.mass_matrix(q) - iiwa.mass_matrix(q)) @ qdd
                + true.nonlinear_effects(q, qd) - iiwa.nonlinear_effects(q, qd) + friction)
    np.testing.assert_allclose(result.mismatch_torque, mismatch, rtol=1e-9, atol=1e-9)
    assert (result.k, result.t, plant.k, plant.t) == (0, 0.0, 1, 1e-3)
    assert not result.payload_attached


def test_encoder_is_exact_by_default_and_seeded_noisy_on_request(iiwa):
    plant = Plant(iiwa, PlantConfig(initial_q=Q0))
    q, qd = plant.measure()
    np.testing.assert_array_equal(q, plant.q)
    q[0] = 99.0
    assert plant.measure()[0][0] == Q0[0]  # readings are copies

    noise = EncoderNoise(position_std=1e-4, velocity_std=2e-3)
    config = PlantConfig(initial_q=Q0, encoder_noise=noise, friction_enabled=False)
    first, second = Plant(iiwa, config), Plant(iiwa, config)
    np.testing.assert_array_equal(first.measure()[0], first.measure()[0])  # one reading per step
    errors = []
    for _ in range(300):
        np.testing.assert_array_equal(first.measure()[1], second.measure()[1])
        q, qd = first.measure()
        errors.append(np.concatenate([q - first.q, qd - first.qd]))
        first.step(np.zeros(7))
        second.step(np.zeros(7))
    std = np.array(errors).std(axis=0)
    np.testing.assert_allclose(std[:7], 1e-4, rtol=0.2)
    np.testing.assert_allclose(std[7:], 2e-3, rtol=0.2)
    # The noise stream is independent of the perturbation stream: same true model either way.
    np.testing.assert_array_equal(first.true_model.mass_matrix(Q0),
                                  Plant(iiwa, PlantConfig()).true_model.mass_matrix(Q0))


@pytest.mark.parametrize('velocity_filter', [0.0, 0.005])
def test_a_position_only_arm_measures_quantised_positions_and_estimates_velocities(
        iiwa, velocity_filter):
    """Quantised to the encoder's counts (within half a count of the truth), and the velocity the
    driver's estimate from them: the difference of the last two readings, through the filter."""
    resolution, period = 2 * np.pi / 2**16, 1e-3
    plant = Plant(iiwa, PlantConfig(initial_q=Q0, initial_qd=QD0, friction_enabled=False,
                                    position_encoder=PositionEncoder(resolution, velocity_filter)))
    q, qd = plant.measure()
    np.testing.assert_array_equal(qd, QD0)   # the first reading: a settled estimate
    gain = period / (velocity_filter + period)
    for _ in range(50):
        plant.step(np.zeros(7))
        q_next, qd_next = plant.measure()
        counts = q_next / resolution
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
        assert np.abs(q_next - plant.q).max() <= resolution / 2 + 1e-12
        np.testing.assert_allclose(qd_next, qd + gain * ((q_next - q) / period - qd),
                                   rtol=1e-12, atol=1e-12)
        q, qd = q_next, qd_next
    assert np.abs(qd - plant.qd).max() < 0.2   # it follows q̇ (a count per step: 0.1 rad/s)
    plant.brake()
    np.testing.assert_array_equal(plant.measure()[1], np.zeros(7))   # braked: at rest


def test_payload_is_a_point_mass_at_the_flange(iiwa):
    """Static check: the extra gravity torque of a point mass m_p at the flange is −J_pᵀ m_p g."""
    payload = Payload(mass=3.0, com=np.array([0.0, 0.0, 0.05]))
    loaded = with_payload(iiwa, payload)
    q = Q0
    extra = loaded.nonlinear_effects(q, np.zeros(7)) - iiwa.nonlinear_effects(q, np.zeros(7))
    model = iiwa.copy().model
    frame = model.getFrameId(iiwa.tip_frame)
    point = model.addFrame(pin.Frame('payload_com', model.frames[frame].parentJoint, frame,
                                     model.frames[frame].placement * pin.SE3(np.eye(3), payload.com),
                                     pin.FrameType.OP_FRAME))
    jacobian = pin.computeFrameJacobian(model, model.createData(), q, point, pin.LOCAL_WORLD_ALIGNED)[:3]
    np.testing.assert_allclose(extra, -jacobian.T @ (payload.mass * model.gravity.linear), rtol=1e-9, atol=1e-9)


def test_payload_switches_on_at_its_attach_time(iiwa):
    config = PlantConfig(initial_q=Q0, payload=Payload(mass=2.0, attach_time=0.0025))
    plant = Plant(iiwa, config)
    attached = [plant.step(np.zeros(7)).payload_attached for _ in range(5)]
    assert attached == [False, False, False, True, True]  # t_k = 0, 1, 2 ms before; 3, 4 ms after
    assert plant.dynamics_model is plant.loaded_model
    tau = np.ones(7)
    q, qd = plant.q.copy(), plant.qd.copy()
    result = plant.step(tau)
    loaded = plant.loaded_model
    np.testing.assert_allclose(result.qdd_start,
                               loaded.forward_dynamics(q, qd, tau - friction_torque(plant.friction, qd)),
                               rtol=1e-12, atol=1e-12)


def test_same_seed_same_run_other_seed_other_arm(iiwa):
    def run(seed):
        plant = Plant(iiwa, PlantConfig(seed=seed, initial_q=Q0))
        for _ in range(50):
            plant.step(np.full(7, 1.0))
        return plant.q
    np.testing.assert_array_equal(run(0), run(0))
    assert not np.allclose(run(0), run(1))


def test_bad_commands_are_rejected_and_lose_nothing(iiwa):
    plant = Plant(iiwa, PlantConfig(initial_q=Q0))
    plant.step(np.zeros(7))
    state = (plant.k, plant.q.copy(), plant.qd.copy())
    for bad in (np.zeros(6), np.full(7, np.nan), [[0.0] * 7]):
        with pytest.raises(ValueError, match='tau_command'):
            plant.step(bad)
    assert plant.k == state[0]
    np.testing.assert_array_equal(plant.q, state[1])
    np.testing.assert_array_equal(plant.qd, state[2])


@pytest.mark.parametrize('change, message', [
    (dict(period=0.0), 'period must be > 0'),
    (dict(integrator='euler'), 'integrator must be one of'),
    (dict(substeps=0), 'substeps must be an integer >= 1'),
    (dict(deviation=1.0), 'deviation must be in'),
])
def test_bad_configuration_is_rejected(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(PlantConfig(), **change)


def test_bad_initial_state_and_payload_are_rejected(iiwa):
    with pytest.raises(ValueError, match='initial_q must have shape'):
        Plant(iiwa, PlantConfig(initial_q=np.zeros(6)))
    beyond = Q0.copy()
    beyond[1] = iiwa.limits.position_upper[1] + 1e-6
    with pytest.raises(ValueError, match='beyond the position limits'):
        Plant(iiwa, PlantConfig(initial_q=beyond))
    with pytest.raises(ValueError, match='mass must be > 0'):
        Payload(mass=0.0)
    with pytest.raises(ValueError, match='not physically consistent'):
        Payload(mass=1.0, inertia=np.diag([1.0, 0.1, 0.1]))


def test_another_arm_with_a_perfect_model_holds_still_under_gravity_compensation(ur5):
    q0 = np.array([0.3, -1.2, 1.0, -0.8, 1.2, 0.2])
    plant = Plant(ur5, PlantConfig(deviation=0.0, friction_enabled=False, initial_q=q0))
    for _ in range(200):
        result = plant.step(ur5.nonlinear_effects(plant.q, plant.qd))
        np.testing.assert_allclose(result.qdd_start, 0, atol=1e-9)
        np.testing.assert_allclose(result.mismatch_torque, 0, atol=1e-9)
    np.testing.assert_allclose(plant.q, q0, atol=1e-9)


def test_a_joint_driven_into_its_limit_stops_there_at_rest(iiwa):
    """Full torque on joint 7 (the lightest link): it reaches its hard stop, and no step ever
    shows a joint beyond its limits."""
    upper = iiwa.limits.position_upper
    plant = Plant(iiwa, PlantConfig(initial_q=Q0))
    command = np.zeros(7)
    stops = []
    for _ in range(2000):
        command[:] = plant.nominal.nonlinear_effects(plant.q, plant.qd)
        command[6] = iiwa.limits.effort[6]
        result = plant.step(command)
        assert (plant.q <= upper).all() and (plant.q >= iiwa.limits.position_lower).all()
        stops.append(result.at_stop[6])
    first = stops.index(True)
    assert first > 10 and np.mean(stops[first:]) > 0.9   # pushed against it from then on
    assert plant.q[6] == upper[6] and plant.qd[6] == 0.0


def test_braked_the_arm_stays_where_it_is_whatever_the_command(iiwa):
    plant = Plant(iiwa, PlantConfig(initial_q=Q0, initial_qd=QD0))
    for _ in range(10):
        plant.step(np.zeros(7))
    plant.brake()
    held = plant.q.copy()
    for _ in range(100):
        result = plant.step(iiwa.limits.effort)
        assert result.substeps == 0 and not result.saturated.any()
        np.testing.assert_array_equal(result.tau_applied, 0.0)
    np.testing.assert_array_equal(plant.q, held)
    np.testing.assert_array_equal(plant.qd, 0.0)
    with pytest.raises(ValueError, match='must be finite'):
        plant.step(np.full(7, np.nan))
    plant.release()
    plant.step(plant.nominal.nonlinear_effects(plant.q, plant.qd) + 1.0)
    assert np.abs(plant.qd).max() > 0.0
