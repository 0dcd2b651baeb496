"""Samples over windows of transitions: the means, the noise they remove, unusable windows."""

import numpy as np
import pytest

from fl_learning.robot_model import RobotModel
from fl_learning.sample_window import (BEFORE_FIRST, SampleWindow, in_sampled_window,
                                       transition_values)

PERIOD = 1e-3


@pytest.fixture(scope='module')
def nominal(ur5_urdf):
    return RobotModel.from_urdf_string(ur5_urdf)


def states(rng, steps: int, n: int = 6, velocity_noise: float = 0.0):
    """A smooth motion (q, q̇) at t_0 … t_steps, q̇ measured with white noise of σ velocity_noise."""
    t = PERIOD * np.arange(steps + 1)[:, None]
    phase = rng.uniform(0, 2 * np.pi, n)
    q = 0.5 * np.sin(2.0 * t + phase)
    qd = 1.0 * np.cos(2.0 * t + phase) + velocity_noise * rng.standard_normal((steps + 1, n))
    return q, qd


def transitions(nominal, rng, q, qd):
    n = q.shape[1]
    return [transition_values(nominal, q[k], qd[k], q[k + 1], qd[k + 1], rng.uniform(-3, 3, n),
                              rng.uniform(-1, 1, n), PERIOD) for k in range(len(q) - 1)]


def test_one_transition_is_the_papers_sample(nominal):
    rng = np.random.default_rng(0)
    q, qd = states(rng, 1)
    qdd_d, f = rng.uniform(-3, 3, (2, 6))
    values = transition_values(nominal, q[0], qd[0], q[1], qd[1], qdd_d, f, PERIOD)
    qdd_g = (qd[1] - qd[0]) / PERIOD
    np.testing.assert_allclose(values.qdd_gramian, qdd_g, rtol=1e-12)
    np.testing.assert_allclose(values.target, nominal.mass_matrix(q[0]) @ (qdd_d - qdd_g) + f,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(values.x, np.concatenate([q[0], qd[0], qdd_g]))
    [sample] = SampleWindow(1, 1).add(7, values)
    assert (sample.index, sample.steps, sample.usable) == (7, 1, True)
    assert sample.values is values


def test_a_window_is_the_mean_of_its_transitions_and_its_gramian_telescopes(nominal):
    rng = np.random.default_rng(1)
    q, qd = states(rng, 40)
    steps = transitions(nominal, rng, q, qd)
    window = SampleWindow(8, 8)
    samples = [s for k, values in enumerate(steps) for s in window.add(k, values)]
    assert [s.index for s in samples] == list(range(40))
    assert [s.usable for s in samples] == [False] * 7 + [True] * 33
    assert {s.reason for s in samples[:7]} == {BEFORE_FIRST}
    for sample in samples[7:]:
        start, end = sample.index - 7, sample.index + 1
        np.testing.assert_allclose(sample.values.qdd_gramian, (qd[end] - qd[start]) / (8 * PERIOD),
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(sample.values.target,
                                   np.mean([v.target for v in steps[start:end]], axis=0), rtol=1e-12)
        np.testing.assert_allclose(sample.values.q, q[start:end].mean(axis=0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sample.values.qd, qd[start:end].mean(axis=0), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize('steps', [1, 4, 16])
def test_a_window_divides_the_acceleration_noise_and_its_correlation_with_the_input(nominal, steps):
    """Module docstring: q̈_g's noise is √2 σ / (N T); X's velocity noise correlates with it by
    −1/√(2N) (the paper's one transition: −1/√2)."""
    rng = np.random.default_rng(2)
    sigma, count = 1e-3, 20_000
    q, clean = states(rng, count)
    noisy = clean + sigma * rng.standard_normal(clean.shape)
    window = SampleWindow(steps, steps)
    velocity_error, acceleration_error = [], []
    for k in range(count):
        values = transition_values(nominal, q[k], noisy[k], q[k + 1], noisy[k + 1], np.zeros(6),
                                   np.zeros(6), PERIOD)
        for sample in window.add(k, values):
            if sample.usable:
                start, end = sample.index - steps + 1, sample.index + 1
                velocity_error.append(sample.values.qd - clean[start:end].mean(axis=0))
                acceleration_error.append(sample.values.qdd_gramian
                                          - (clean[end] - clean[start]) / (steps * PERIOD))
    velocity_error, acceleration_error = np.ravel(velocity_error), np.ravel(acceleration_error)
    assert np.corrcoef(velocity_error, acceleration_error)[0, 1] == pytest.approx(
        -1 / np.sqrt(2 * steps), abs=0.02)
    assert np.std(acceleration_error) == pytest.approx(np.sqrt(2) * sigma / (steps * PERIOD), rel=0.03)


def test_an_unusable_transition_makes_every_window_holding_it_unusable(nominal):
    rng = np.random.default_rng(3)
    q, qd = states(rng, 12)
    steps = transitions(nominal, rng, q, qd)
    window = SampleWindow(3, 3)
    samples = {}
    for k, values in enumerate(steps):
        for sample in window.add(k, None if k == 6 else values, 'torque saturated over the step'):
            samples[sample.index] = sample
    unusable = sorted(k for k, s in samples.items() if not s.usable)
    assert unusable == [0, 1, 6, 7, 8]
    assert samples[7].reason == 'torque saturated over the step'


def test_out_of_order_transitions_give_each_window_once(nominal):
    rng = np.random.default_rng(4)
    q, qd = states(rng, 30)
    steps = transitions(nominal, rng, q, qd)
    order = [0] + list(rng.permutation(np.arange(1, 30)))
    reference = SampleWindow(4, 40)
    in_order = {s.index: s for k, v in enumerate(steps) for s in reference.add(k, v)}
    window = SampleWindow(4, 40)
    shuffled = [s for k in order for s in window.add(int(k), steps[k])]
    assert sorted(s.index for s in shuffled) == list(range(30))
    for sample in shuffled:
        if sample.usable:
            np.testing.assert_allclose(sample.values.x, in_order[sample.index].values.x, rtol=1e-12)
    with pytest.raises(ValueError, match='already added'):
        window.add(5, steps[5])


def test_old_transitions_are_forgotten_and_bad_sizes_refused(nominal):
    rng = np.random.default_rng(5)
    q, qd = states(rng, 1)
    values = transitions(nominal, rng, q, qd)[0]
    window = SampleWindow(2, 10)
    for k in range(1000):
        window.add(k, values)
    assert len(window) <= 11
    assert window.add(500, values) == []     # arrived after it was forgotten: ignored
    with pytest.raises(ValueError, match='steps'):
        SampleWindow(0, 5)
    with pytest.raises(ValueError, match='horizon'):
        SampleWindow(4, 3)


@pytest.mark.parametrize('stride, steps', [(1, 1), (4, 1), (4, 2), (4, 16), (5, 3)])
def test_the_transitions_computed_are_those_of_the_windows_of_the_samples_learnt(stride, steps):
    needed = {i for end in range(0, 400, stride) for i in range(end - steps + 1, end + 1)}
    assert {i for i in range(-20, 200) if in_sampled_window(i, stride, steps)} & set(range(200)) \
        == needed & set(range(200))
