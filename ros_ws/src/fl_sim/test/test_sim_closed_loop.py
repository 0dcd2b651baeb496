"""The chain on the real iiwa model: plant → Gramian → learning target → compensation (eqs. 6–13)."""

import dataclasses

import numpy as np
import pytest

from fl_learning.controller import CompensatedFL
from fl_learning.settings import LearningSettings, build_learner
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
        self.plant, self.nominal = plant, nominal

    def predict(self, q, qd, qdd_desired):
        true = self.plant.dynamics_model
        return (true.inverse_dynamics(q, qd, qdd_desired) - self.nominal.inverse_dynamics(q, qd, qdd_desired)
                + self.plant.friction_torque(qd))



def test_perfect_model_makes_the_arm_a_double_integrator(iiwa, iiwa_task):
    """No deviation, no friction, f = 0: q̈ = q̈_d and the Gramian returns q̈_d, both to ≤ 1e-9."""
    plant = Plant(iiwa, start(iiwa_task, integrator='zoh_exact', deviation=0.0, friction_enabled=False))
    log = run_closed_loop(plant, CompensatedFL(iiwa), None, iiwa_task, STEPS)
    assert np.abs(log.qdd_desired).max() > 1.0
    assert np.abs(log.qdd_start - log.qdd_desired).max() <= 1e-9
    assert np.abs(log.qdd_gramian - log.qdd_desired).max() <= 1e-9
    np.testing.assert_allclose(log.mismatch_torque, 0, atol=1e-9)


def test_target_is_the_true_mismatch_torque_without_any_torque_measurement(iiwa, iiwa_task):
    """20 % deviation + friction, zoh_exact: Y_k = (M − M̂)q̈ + (η − η̂) + τ_f at every step, ≤ 1e-6 relative."""
    plant = Plant(iiwa, start(iiwa_task, integrator='zoh_exact'))
    log = run_closed_loop(plant, CompensatedFL(iiwa), None, iiwa_task, STEPS)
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
    log = run_closed_loop(plant, CompensatedFL(iiwa, OracleCompensator(plant, iiwa)), None, iiwa_task, STEPS)
    assert np.abs(log.compensation).max() > 1.0
    assert np.abs(log.qdd_start - log.qdd_desired).max() <= 1e-9
    plain = run_closed_loop(Plant(iiwa, start(iiwa_task, integrator=integrator)), CompensatedFL(iiwa), None, iiwa_task, STEPS)
    reference = np.array([iiwa_task.reference.sample(t)[0] for t in log.t])
    compensated, uncompensated = np.abs(log.q - reference).max(), np.abs(plain.q - reference).max()
    print(f'{integrator}: max tracking error {uncompensated:.3e} rad plain FL, {compensated:.3e} rad with oracle f')
    assert compensated < 0.02 * uncompensated


def test_on_the_realistic_integrator_the_target_error_is_small_against_the_mismatch(iiwa, iiwa_task):
    """rk4: q̈_g is the true mean acceleration; its offset to q̈(t_k) costs a small fraction of Y."""
    plant = Plant(iiwa, start(iiwa_task))
    log = run_closed_loop(plant, CompensatedFL(iiwa), None, iiwa_task, 2 * STEPS)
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


def spied_learner(iiwa, period, delay, stride=1, first_fit_at=0.0):
    """A learner on a version schedule whose GP records the samples it absorbs, in order."""
    settings = LearningSettings(model_period=period * 1e-3, model_delay=delay * 1e-3, stride=stride,
                                first_fit_at=first_fit_at)
    learner = build_learner(iiwa, settings)
    absorbed, absorb = [], learner.learner.absorb

    def spy(x, y):
        absorbed.append((x.copy(), y.copy()))
        return absorb(x, y)

    learner.learner.absorb = spy
    return learner, absorbed


@pytest.mark.parametrize('period, delay, stride', [(1, 1, 1), (10, 10, 1), (5, 3, 4)])
def test_the_controller_predicts_with_the_version_its_schedule_gives(iiwa, iiwa_task, period,
                                                                     delay, stride):
    """Version j learns the samples i < j P (on the stride) and is used over [j P + D, (j+1) P + D):
    P = D = 1 is the sample of step k − 2 learnt before the command of step k."""
    plant = Plant(iiwa, start(iiwa_task, encoder_noise=EncoderNoise(1e-6, 1e-4)))
    learner, absorbed = spied_learner(iiwa, period, delay, stride)
    steps = 60
    log = run_closed_loop(plant, CompensatedFL(iiwa), learner, iiwa_task, steps)
    k = np.arange(steps)
    version = np.maximum(0, (k - delay) // period)
    expected = -(-(version * period) // stride)   # samples i < j P with i ≡ 0 mod stride
    np.testing.assert_array_equal(log.samples_absorbed, expected)
    if (period, delay) == (1, 1):
        np.testing.assert_array_equal(log.samples_absorbed[2:], -(-(k[2:] - 1) // stride))
    assert len(absorbed) >= expected[-1]      # and what was learnt after the last version made
    for n, (x, y) in enumerate(absorbed):
        i = n * stride
        np.testing.assert_array_equal(x, np.concatenate([log.q_measured[i], log.qd_measured[i],
                                                         log.qdd_gramian[i]]))
        np.testing.assert_array_equal(y, log.target[i])
    assert not np.array_equal(log.q_measured, log.q)  # the controller side only saw noisy readings
    # What the controller adds is the learner's snapshot at each version, nothing newer.
    assert np.abs(log.compensation[:period + delay]).max() == 0.0
    assert np.abs(log.compensation[-1]).max() > 0.0


def test_a_sample_window_feeds_the_mean_of_its_transitions(iiwa, iiwa_task):
    """sample_window 3: sample k is the mean over transitions k-2..k, the first two are unusable."""
    plant = Plant(iiwa, start(iiwa_task, encoder_noise=EncoderNoise(1e-6, 1e-4)))
    learner, absorbed = spied_learner(iiwa, 1, 1)
    run = run_closed_loop(plant, CompensatedFL(iiwa), learner, iiwa_task, 30, sample_window=3)
    log = run
    assert len(absorbed) == 30 - 2   # samples 2 … 29, learnt as they come
    for k, (x, y) in enumerate(absorbed[:-1], start=2):   # the last one ends past the log
        steps = slice(k - 2, k + 1)
        np.testing.assert_allclose(x[:7], log.q_measured[steps].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(x[14:], log.qdd_gramian[steps].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(x[14:], (log.qd_measured[k + 1] - log.qd_measured[k - 2]) / 3e-3,
                                   rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(y, log.target[steps].mean(axis=0), rtol=1e-12)


def test_closed_loop_is_deterministic_and_resumes_from_the_plant_state(iiwa, iiwa_task):
    config = start(iiwa_task, encoder_noise=EncoderNoise(1e-5, 1e-3), seed=7)
    whole = run_closed_loop(Plant(iiwa, config), CompensatedFL(iiwa), None, iiwa_task, 60)
    plant = Plant(iiwa, config)
    first = run_closed_loop(plant, CompensatedFL(iiwa), None, iiwa_task, 30)
    second = run_closed_loop(plant, CompensatedFL(iiwa), None, iiwa_task, 30)
    np.testing.assert_array_equal(np.concatenate([first.target, second.target]), whole.target)
    np.testing.assert_array_equal(second.t, whole.t[30:])


def test_another_arm_runs_the_same_chain(ur5):
    task = PdTracking(SinusoidalReference(initial=np.array([0.3, -1.2, 1.0, -0.8, 1.2, 0.2]),
                                          amplitude=np.full(6, 0.3), frequency=np.full(6, 0.5)))
    plant = Plant(ur5, start(task, integrator='zoh_exact'))
    log = run_closed_loop(plant, CompensatedFL(ur5), None, task, 300)
    error = np.linalg.norm(log.target - log.mismatch_torque, axis=1)
    assert (error <= 1e-6 * np.linalg.norm(log.mismatch_torque, axis=1)).all()


def test_bad_arguments_are_rejected(iiwa, iiwa_task):
    plant = Plant(iiwa, start(iiwa_task))
    with pytest.raises(ValueError, match='delay must be an integer >= 1'):
        build_learner(iiwa, LearningSettings(model_delay=0.0))
    with pytest.raises(ValueError, match='steps'):
        run_closed_loop(plant, CompensatedFL(iiwa), None, iiwa_task, 0)
    with pytest.raises(ValueError, match='qdd_source output must have shape'):
        run_closed_loop(plant, CompensatedFL(iiwa), None, lambda k, t, q, qd: np.zeros(6), 10)
    assert plant.k == 0


def test_a_stale_command_s_target_is_the_true_mismatch_where_eq_12_is_biased(iiwa, iiwa_task):
    """The drive applies over step 10 the command computed at x_0 (realtime: held for 10 ms):
    Y = τ_0 − τ̂(x_10, q̈_g) is the mismatch the arm has at x_10 (zoh_exact: q̈_g is the step's
    exact acceleration); eq. 12 with that command's q̈_d and f is off (0.54 N m when written,
    the arm moving at 0.8 rad/s on every joint)."""
    from fl_learning.sample_window import transition_values
    moving = dataclasses.replace(start(iiwa_task, integrator='zoh_exact'),
                                 initial_qd=np.full(7, 0.8))
    plant = Plant(iiwa, moving)
    law, qdd_desired = CompensatedFL(iiwa), np.full(7, 0.5)
    stale = law.command(*plant.measure(), qdd_desired).torque.tau   # computed at x_0
    for _ in range(10):
        plant.step(law.command(*plant.measure(), qdd_desired).torque.tau)
    q, qd = plant.measure()
    truth = plant.step(stale).mismatch_torque
    q_next, qd_next = plant.measure()
    zero = np.zeros(7)
    unbiased = transition_values(iiwa, q, qd, q_next, qd_next, qdd_desired, zero, 1e-3, stale)
    eq_12 = transition_values(iiwa, q, qd, q_next, qd_next, qdd_desired, zero, 1e-3)
    print(f'|Y - mismatch|: {np.abs(unbiased.target - truth).max():.2e} N m stale form, '
          f'{np.abs(eq_12.target - truth).max():.2e} N m eq. 12')
    np.testing.assert_allclose(unbiased.target, truth, atol=1e-6)
    assert np.abs(eq_12.target - truth).max() > 0.1
