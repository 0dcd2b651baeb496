"""The chain on the real iiwa model: plant → Gramian → learning target → compensation (eqs. 6–13)."""

import numpy as np
import pytest

from fl_learning.controller import CompensatedFL
from fl_mpc.reference import SinusoidalReference
from fl_sim.closed_loop import PdTracking, run_closed_loop
from fl_sim.encoder import EncoderNoise
from fl_sim.plant import Plant, PlantConfig

STEPS = 1000  # 1 s


def start(task, **config):
    q0, qd0, _ = task.reference.sample(0.0)
    return PlantConfig(initial_q=q0, initial_qd=qd0, **config)


class OracleCompensator:
    """f = the plant's true mismatch at (q, q̇, q̈_d): what a perfectly learned regressor predicts."""

    def __init__(self, plant: Plant, nominal) -> None:
        self.plant, self.nominal, self.samples = plant, nominal, []

    def predict(self, q, qd, qdd_desired):
        true = self.plant.dynamics_model
        return (true.inverse_dynamics(q, qd, qdd_desired) - self.nominal.inverse_dynamics(q, qd, qdd_desired)
                + self.plant.friction_torque(qd))

    def absorb(self, x, y):
        self.samples.append((x, y))

    def reset(self):
        self.samples.clear()


def test_perfect_model_makes_the_arm_a_double_integrator(iiwa, iiwa_task):
    """No deviation, no friction, f = 0: q̈ = q̈_d and the Gramian returns q̈_d, both to ≤ 1e-9."""
    plant = Plant(iiwa, start(iiwa_task, integrator='zoh_exact', deviation=0.0, friction_enabled=False))
    log = run_closed_loop(plant, CompensatedFL(iiwa, None), iiwa_task, STEPS)
    assert np.abs(log.qdd_desired).max() > 1.0
    assert np.abs(log.qdd_start - log.qdd_desired).max() <= 1e-9
    assert np.abs(log.qdd_gramian - log.qdd_desired).max() <= 1e-9
    np.testing.assert_allclose(log.mismatch_torque, 0, atol=1e-9)


def test_target_is_the_true_mismatch_torque_without_any_torque_measurement(iiwa, iiwa_task):
    """20 % deviation + friction, zoh_exact: Y_k = (M − M̂)q̈ + (η − η̂) + τ_f at every step, ≤ 1e-6 relative."""
    plant = Plant(iiwa, start(iiwa_task, integrator='zoh_exact'))
    log = run_closed_loop(plant, CompensatedFL(iiwa, None), iiwa_task, STEPS)
    assert not log.saturated.any()
    size = np.linalg.norm(log.mismatch_torque, axis=1)
    error = np.linalg.norm(log.target - log.mismatch_torque, axis=1)
    assert size.min() > 1.0  # a real mismatch: 20 % of the gravity torques
    assert np.abs(log.qdd_start - log.qdd_desired).max() > 1.0  # ... that plain FL does not cancel
    print(f'zoh_exact: max |Y - mismatch| / |mismatch| = {(error / size).max():.2e}')
    assert (error <= 1e-6 * size).all()


@pytest.mark.parametrize('integrator', ['zoh_exact', 'rk4'])
def test_true_mismatch_as_compensation_linearizes_the_arm_exactly(iiwa, iiwa_task, integrator):
    """Oracle f: q̈(t_k) = q̈_d,k to ≤ 1e-9 — the target eq. (12) is the right quantity to learn."""
    plant = Plant(iiwa, start(iiwa_task, integrator=integrator))
    log = run_closed_loop(plant, CompensatedFL(iiwa, OracleCompensator(plant, iiwa)), iiwa_task, STEPS)
    assert np.abs(log.compensation).max() > 1.0
    assert np.abs(log.qdd_start - log.qdd_desired).max() <= 1e-9
    plain = run_closed_loop(Plant(iiwa, start(iiwa_task, integrator=integrator)), CompensatedFL(iiwa, None), iiwa_task, STEPS)
    reference = np.array([iiwa_task.reference.sample(t)[0] for t in log.t])
    compensated, uncompensated = np.abs(log.q - reference).max(), np.abs(plain.q - reference).max()
    print(f'{integrator}: max tracking error {uncompensated:.3e} rad plain FL, {compensated:.3e} rad with oracle f')
    assert compensated < 0.02 * uncompensated


def test_on_the_realistic_integrator_the_target_error_is_small_against_the_mismatch(iiwa, iiwa_task):
    """rk4: q̈_g is the true mean acceleration; its offset to q̈(t_k) costs a small fraction of Y."""
    plant = Plant(iiwa, start(iiwa_task))
    log = run_closed_loop(plant, CompensatedFL(iiwa, None), iiwa_task, 2 * STEPS)
    assert np.abs(log.qdd_gramian - log.qdd_mean).max() <= 1e-9
    offset = np.abs(log.qdd_gramian - log.qdd_start)
    error = log.target - log.mismatch_torque
    per_joint = np.sqrt(np.mean(error**2, axis=0) / np.mean(log.mismatch_torque**2, axis=0))
    per_step = np.linalg.norm(error, axis=1) / np.linalg.norm(log.mismatch_torque, axis=1)
    print(f'rk4: |q̈_g - q̈_mean| <= {np.abs(log.qdd_gramian - log.qdd_mean).max():.1e}, |q̈_g - q̈(t_k)| '
          f'median {np.median(offset):.2e} max {offset.max():.2e} rad/s²; |Y - mismatch| / |mismatch| '
          f'median {np.median(per_step):.2e} p99 {np.percentile(per_step, 99):.2e}; RMS ratio per joint '
          f'{np.array2string(per_joint, precision=4)}')
    assert np.percentile(per_step, 99) <= 0.01
    assert (per_joint <= 0.05).all()
    # Joint 7 is held at rest, inside the steep part of its friction: no step-to-step chatter.
    resting = log.qdd_mean[:, 6]
    assert np.abs(log.qd[:, 6]).max() < 0.05
    assert np.mean(np.sign(resting[1:]) != np.sign(resting[:-1])) < 0.01


class Recorder:
    def __init__(self):
        self.absorbed, self.at_predict = [], []

    def predict(self, q, qd, qdd_desired):
        self.at_predict.append(len(self.absorbed))
        return np.zeros(7)

    def absorb(self, x, y):
        self.absorbed.append((x.copy(), y.copy()))

    def reset(self):
        self.absorbed.clear()


@pytest.mark.parametrize('delay', [1, 2, 5])
def test_samples_reach_the_compensator_after_the_configured_delay(iiwa, iiwa_task, delay):
    recorder = Recorder()
    plant = Plant(iiwa, start(iiwa_task, encoder_noise=EncoderNoise(1e-6, 1e-4)))
    log = run_closed_loop(plant, CompensatedFL(iiwa, recorder, sample_delay=delay, stride=1), iiwa_task, 40)
    expected = np.maximum(0, np.arange(40) - delay + 1)
    np.testing.assert_array_equal(recorder.at_predict, expected)
    np.testing.assert_array_equal(log.samples_absorbed, expected)
    for i, (x, y) in enumerate(recorder.absorbed):
        np.testing.assert_array_equal(x, np.concatenate([log.q_measured[i], log.qd_measured[i], log.qdd_gramian[i]]))
        np.testing.assert_array_equal(y, log.target[i])
    assert not np.array_equal(log.q_measured, log.q)  # the controller side only saw noisy readings


def test_a_sample_window_feeds_the_mean_of_its_transitions(iiwa, iiwa_task):
    """sample_window 3: sample k is the mean over transitions k-2..k, the first two are unusable."""
    recorder = Recorder()
    plant = Plant(iiwa, start(iiwa_task, encoder_noise=EncoderNoise(1e-6, 1e-4)))
    log = run_closed_loop(plant, CompensatedFL(iiwa, recorder, sample_delay=1, stride=1), iiwa_task, 30,
                          sample_window=3)
    assert len(recorder.absorbed) == 30 - 1 - 2
    for k, (x, y) in enumerate(recorder.absorbed, start=2):
        steps = slice(k - 2, k + 1)
        np.testing.assert_allclose(x[:7], log.q_measured[steps].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(x[14:], log.qdd_gramian[steps].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(x[14:], (log.qd_measured[k + 1] - log.qd_measured[k - 2]) / 3e-3,
                                   rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(y, log.target[steps].mean(axis=0), rtol=1e-12)


def test_closed_loop_is_deterministic_and_resumes_from_the_plant_state(iiwa, iiwa_task):
    config = start(iiwa_task, encoder_noise=EncoderNoise(1e-5, 1e-3), seed=7)
    whole = run_closed_loop(Plant(iiwa, config), CompensatedFL(iiwa, None), iiwa_task, 60)
    plant = Plant(iiwa, config)
    first = run_closed_loop(plant, CompensatedFL(iiwa, None), iiwa_task, 30)
    second = run_closed_loop(plant, CompensatedFL(iiwa, None), iiwa_task, 30)
    np.testing.assert_array_equal(np.concatenate([first.target, second.target]), whole.target)
    np.testing.assert_array_equal(second.t, whole.t[30:])


def test_another_arm_runs_the_same_chain(ur5):
    task = PdTracking(SinusoidalReference(initial=np.array([0.3, -1.2, 1.0, -0.8, 1.2, 0.2]),
                                          amplitude=np.full(6, 0.3), frequency=np.full(6, 0.5)))
    plant = Plant(ur5, start(task, integrator='zoh_exact'))
    log = run_closed_loop(plant, CompensatedFL(ur5, None), task, 300)
    error = np.linalg.norm(log.target - log.mismatch_torque, axis=1)
    assert (error <= 1e-6 * np.linalg.norm(log.mismatch_torque, axis=1)).all()


def test_bad_arguments_are_rejected(iiwa, iiwa_task):
    plant = Plant(iiwa, start(iiwa_task))
    with pytest.raises(ValueError, match='sample_delay'):
        CompensatedFL(iiwa, None, sample_delay=0)
    with pytest.raises(ValueError, match='steps'):
        run_closed_loop(plant, CompensatedFL(iiwa, None), iiwa_task, 0)
    with pytest.raises(ValueError, match='qdd_source output must have shape'):
        run_closed_loop(plant, CompensatedFL(iiwa, None), lambda k, t, q, qd: np.zeros(6), 10)
    assert plant.k == 0
