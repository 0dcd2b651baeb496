"""The compiled plant step equals a plain Pinocchio/NumPy one to round-off, over whole runs."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from fl_sim.chain_dynamics import SerialChain, UnsupportedModel
from fl_sim.friction import FrictionParameters
from fl_sim.payload import Payload
from fl_sim.plant import Plant, PlantConfig

STEPS = 2000  # 2 s of the paper's task
TOLERANCE = 1e-9


def friction_reference(params, qd):
    """τ_f of the friction module's docstring, in NumPy (tanh included)."""
    level = params.coulomb + (params.static - params.coulomb) * np.exp(-(qd / params.stribeck_velocity)**2)
    return params.viscous * qd + level * np.tanh(qd / params.smoothing_velocity)


class ReferencePlant:
    """The plant step written out plainly: saturation, RK4 (or the exact ZOH update) of
    q̈ = pin.aba(q, q̇, τ − τ_f(q̇)), the hard stops, ground truth from pin.rnea of both models."""

    def __init__(self, plant: Plant) -> None:
        self.plant, self.q, self.qd = plant, plant.q.copy(), plant.qd.copy()
        self.friction = plant.friction

    def acceleration(self, model, q, qd, tau):
        friction = 0.0 if self.friction is None else friction_reference(self.friction, qd)
        return pin.aba(model.model, model.data, q, qd, tau - friction).copy()

    def step(self, command, model, substeps):
        config, nominal = self.plant.config, self.plant.nominal
        effort = nominal.limits.effort
        tau = np.minimum(np.maximum(command, -effort), effort)
        q, qd, period = self.q, self.qd, config.period
        start = self.acceleration(model, q, qd, tau)
        if config.integrator == 'zoh_exact':
            q_next, qd_next = q + period * qd + period**2 / 2 * start, qd + period * start
        else:
            h = period / substeps
            q_next, qd_next = q.copy(), qd.copy()
            for _ in range(substeps):
                v1, a1 = qd_next, self.acceleration(model, q_next, qd_next, tau)
                v2 = qd_next + h / 2 * a1
                a2 = self.acceleration(model, q_next + h / 2 * v1, v2, tau)
                v3 = qd_next + h / 2 * a2
                a3 = self.acceleration(model, q_next + h / 2 * v2, v3, tau)
                v4 = qd_next + h * a3
                a4 = self.acceleration(model, q_next + h * v3, v4, tau)
                q_next = q_next + h / 6 * (v1 + 2 * v2 + 2 * v3 + v4)
                qd_next = qd_next + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        lower, upper = nominal.limits.position_lower, nominal.limits.position_upper
        stopped = (q_next < lower) | (q_next > upper)       # the hard stops: at the limit, at rest
        q_next = np.clip(q_next, lower, upper)
        if stopped.any():   # the impulse λ on the stopped joints S with q̇⁺_S = 0
            mass = pin.crba(model.model, model.data, q_next)   # its upper triangle is M
            inverse = np.linalg.inv(np.triu(mass) + np.triu(mass, 1).T)
            S = np.flatnonzero(stopped)
            impulse = np.linalg.solve(inverse[np.ix_(S, S)], qd_next[S])
            qd_next = qd_next - inverse[:, S] @ impulse
            qd_next[S] = 0.0
        friction = np.zeros_like(qd) if self.friction is None else friction_reference(self.friction, qd)
        mismatch = (pin.rnea(model.model, model.data, q, qd, start)
                    - pin.rnea(nominal.model, nominal.data, q, qd, start) + friction)
        truth = dict(tau_applied=tau, qdd_start=start, qdd_mean=(qd_next - qd) / period,
                     friction_torque=friction, mismatch_torque=mismatch)
        self.q, self.qd = q_next, qd_next
        return truth, np.abs(command) > effort


def run_both(plant: Plant, steps: int, command) -> tuple[float, int]:
    """Closed loops of ``plant`` and its :class:`ReferencePlant`, each commanded from its own state;
    ground truth compared every step. Returns the largest |x − x_reference| [rad, rad/s] and how
    many steps saturated."""
    reference = ReferencePlant(plant)
    worst, saturated = 0.0, 0
    for k in range(steps):
        t = plant.t
        result = plant.step(command(k, t, plant.q, plant.qd))
        truth, saturated_reference = reference.step(
            command(k, t, reference.q, reference.qd),
            plant.loaded_model if result.payload_attached else plant.true_model, result.substeps)
        np.testing.assert_array_equal(result.saturated, saturated_reference, err_msg=f'step {k}')
        for name, expected in truth.items():
            np.testing.assert_allclose(getattr(result, name), expected, rtol=TOLERANCE, atol=TOLERANCE,
                                       err_msg=f'{name} at step {k}')
        worst = max(worst, np.abs(plant.q - reference.q).max(), np.abs(plant.qd - reference.qd).max())
        saturated += result.saturated.any()
    return worst, saturated


def feedback_linearization(model, task):
    """τ = M̂ q̈_d + η̂ with q̈_d the task's PD law: nominal FL (eq. 6) on the true state."""
    return lambda k, t, q, qd: model.inverse_dynamics(q, qd, task(k, t, q, qd))


def on_task(task, **config):
    q0, qd0, _ = task.reference.sample(0.0)
    return PlantConfig(initial_q=q0, initial_qd=qd0, **config)


@pytest.mark.parametrize('integrator', ['rk4', 'zoh_exact'])
def test_paper_task_under_feedback_linearization_follows_the_reference_plant(iiwa, iiwa_task, integrator):
    """20 % deviation and friction, 2 s: the same states to 1e-9 rad and rad/s, the same ground truth."""
    plant = Plant(iiwa, on_task(iiwa_task, integrator=integrator))
    start = plant.q.copy()
    worst, _ = run_both(plant, STEPS, feedback_linearization(iiwa, iiwa_task))
    print(f'{integrator}: max |x - x_reference| over {STEPS} steps = {worst:.1e}')
    assert worst <= TOLERANCE
    assert np.abs(plant.q - start).max() > 0.3  # the arm did travel along the task


def test_payload_friction_off_and_saturation_follow_the_reference_plant(iiwa, iiwa_task):
    """A payload attached mid-run, no friction, and commands beyond the effort limits."""
    payload = Payload(mass=3.0, com=np.array([0.0, 0.0, 0.05]), attach_time=0.2)
    plant = Plant(iiwa, on_task(iiwa_task, payload=payload, friction_enabled=False))
    law = feedback_linearization(iiwa, iiwa_task)

    def boosted(k, t, q, qd):
        return law(k, t, q, qd) * (1.0 if k % 50 else 20.0)

    worst, saturated = run_both(plant, 500, boosted)
    assert worst <= TOLERANCE
    assert saturated == 10 and plant.payload_attached


def test_another_arm_in_open_loop_follows_the_reference_plant(ur5):
    """UR5, perturbed, with friction (its URDF has none): gravity held, plus a sinusoid."""
    q0 = np.array([0.3, -1.2, 1.0, -0.8, 1.2, 0.2])
    friction = FrictionParameters(*(np.full(6, value) for value in (0.2, 0.3, 0.45, 0.2, 0.05)))
    plant = Plant(ur5, PlantConfig(initial_q=q0, friction=friction))
    hold = ur5.nonlinear_effects(q0, np.zeros(6))

    def torque(k, t, q, qd):
        return hold + 5.0 * np.sin(7.0 * t)

    worst, _ = run_both(plant, 500, torque)
    assert worst <= TOLERANCE
    assert np.abs(plant.q - q0).max() > 0.01


def test_a_model_the_compiled_dynamics_lack_runs_on_pinocchio(iiwa, iiwa_task, monkeypatch):
    compiled = Plant(iiwa, on_task(iiwa_task))

    def refuse(model):
        raise UnsupportedModel('pretend')

    monkeypatch.setattr(SerialChain, 'from_model', refuse)
    fallback = Plant(iiwa, on_task(iiwa_task))
    assert fallback._chains is None and compiled._chains is not None
    law = feedback_linearization(iiwa, iiwa_task)
    for k in range(300):
        first = compiled.step(law(k, compiled.t, compiled.q, compiled.qd))
        second = fallback.step(law(k, fallback.t, fallback.q, fallback.qd))
        for field in dataclasses.fields(first):
            np.testing.assert_allclose(getattr(second, field.name), getattr(first, field.name),
                                       rtol=TOLERANCE, atol=TOLERANCE)


def test_a_compiled_step_that_disagrees_with_pinocchio_is_refused_at_construction(iiwa, monkeypatch):
    """What a stale numba cache would look like: compiled dynamics that are not the model's."""
    build = SerialChain.from_model

    def heavier(model):
        chain = build(model)
        chain.gravity[2] *= 1.01
        return chain

    monkeypatch.setattr(SerialChain, 'from_model', heavier)
    with pytest.raises(RuntimeError, match='compiled plant step disagrees with Pinocchio'):
        Plant(iiwa, PlantConfig())


def test_a_diverging_step_keeps_the_state(iiwa):
    plant = Plant(iiwa, PlantConfig(initial_qd=np.full(7, 1e200)))
    q, qd = plant.q.copy(), plant.qd.copy()
    with pytest.raises(FloatingPointError, match='diverged at t = 0.0 s'):
        plant.step(np.zeros(7))
    assert plant.k == 0
    np.testing.assert_array_equal(plant.q, q)
    np.testing.assert_array_equal(plant.qd, qd)
