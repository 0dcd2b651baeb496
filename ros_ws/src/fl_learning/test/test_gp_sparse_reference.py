"""SparseOnlineGP against a plain dense NumPy reference of its update (the compiled version
before P and C were stored as packed triangles with deferred changes), and the deferral's
invisibility: reading the model between updates changes no later result by a bit."""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from fl_learning.gp import Hyperparameters, SparseConfig, SparseOnlineGP
from fl_learning.gp.kernel import SquaredExponentialARD

TINY = 1e-12   # sparse._TINY


@pytest.fixture(autouse=True)
def single_blas_thread():
    with threadpool_limits(1):
        yield


class DenseReference:
    """The module docstring's update with full P, C (n, m, m), every change applied at once;
    the model's kernel evaluation and refactor (other round-off there grows to ~1e-8 in α)."""

    def __init__(self, hyperparameters: Hyperparameters, config: SparseConfig):
        n, d, m = hyperparameters.n_out, hyperparameters.dim, config.capacity + 1
        self.config = config
        self.kernel = SquaredExponentialARD(hyperparameters)
        self.signal = np.asarray(hyperparameters.signal_variance, dtype=float)
        self.noise = np.asarray(hyperparameters.noise_variance, dtype=float)
        self.inputs = np.zeros((m, d))
        self.active = np.zeros(m, dtype=bool)
        self.P = np.zeros((n, m, m))
        self.C = np.zeros((n, m, m))
        self.alpha = np.zeros((n, m))
        self.D = np.zeros((n, m))
        self.changes = 0

    def update(self, x, y):
        config, signal = self.config, self.signal
        k = self.kernel.cross(self.inputs, x) * self.active         # free slots have zero P, C, α
        h = np.einsum('nij,nj->ni', self.P, k)
        ck = np.einsum('nij,nj->ni', self.C, k)
        residual = y - np.sum(k * self.alpha, axis=1)
        variance = np.clip(signal + np.sum(k * ck, axis=1), 0.0, signal)
        unexplained = np.maximum(signal - np.sum(k * h, axis=1), 0.0)
        added = removed = -1
        if not self.active.any() or np.max(unexplained / signal) > config.novelty_threshold:
            added = slot = int(np.flatnonzero(~self.active)[0])
            pivot = np.maximum(unexplained, config.min_pivot * signal) + config.jitter * signal
            border = h.copy()
            border[:, slot] = -1.0
            self.P += border[:, :, None] * border[:, None, :] / pivot[:, None, None]
            h -= border * (unexplained / pivot)[:, None]
            k[:, slot] = signal
            self.D[:, slot] = pivot - unexplained
            self.inputs[slot], self.active[slot] = x, True
        gain = ck + h
        along = np.maximum(np.sum(k * gain, axis=1), TINY * signal)
        prior = np.sum(k * h, axis=1)
        inflation = np.minimum(config.forgetting_rate, np.maximum(prior - along, 0.0) / along)
        innovation = self.noise + variance + inflation * along
        scale = 1.0 + inflation
        v = gain * scale[:, None]
        self.alpha += v * (residual / innovation)[:, None]
        shrink = inflation / (along * scale**2) - 1.0 / innovation
        self.C += shrink[:, None, None] * v[:, :, None] * v[:, None, :]
        if self.active.sum() > config.capacity:
            slots = np.flatnonzero(self.active)
            diagonal = self.P[:, slots, slots]
            scores = np.max(np.abs(self.alpha[:, slots]) / (diagonal * np.sqrt(signal)[:, None]),
                            axis=0)
            removed = slot = int(slots[np.argmin(scores)])
            column = self.P[:, :, slot].copy()
            a = column / column[:, slot, None]
            self.alpha -= self.alpha[:, slot, None] * a
            self.P -= column[:, :, None] * column[:, None, :] / column[:, slot, None, None]
            b = self.C[:, :, slot] - 0.5 * self.C[:, slot, slot, None] * a
            self.C -= a[:, :, None] * b[:, None, :] + b[:, :, None] * a[:, None, :]
            for matrix in (self.P, self.C):
                matrix[:, slot, :] = 0.0
                matrix[:, :, slot] = 0.0
            self.alpha[:, slot] = self.D[:, slot] = 0.0
            self.inputs[slot], self.active[slot] = 0.0, False
        self.changes += (added >= 0) + (removed >= 0)
        if self.changes >= config.refactor_interval:
            self.refactor()
        return residual, added, removed

    def refactor(self):
        self.changes = 0
        self.C = 0.5 * (self.C + np.swapaxes(self.C, 1, 2))
        slots = np.flatnonzero(self.active)
        gram = self.kernel.matrix(self.inputs[slots], self.inputs[slots])
        gram += self.D[:, slots, None] * np.eye(slots.size)
        inverse_factor = np.linalg.inv(np.linalg.cholesky(gram))
        self.P[:, slots[:, None], slots[None, :]] = np.swapaxes(inverse_factor, 1, 2) @ inverse_factor

    def predict(self, queries):
        k = self.kernel.matrix(queries, self.inputs) * self.active
        mean = np.einsum('nbm,nm->bn', k, self.alpha)
        quadratic = np.einsum('nbm,nmc,nbc->bn', k, self.C, k)
        return mean, np.clip(self.signal + quadratic, 0.0, self.signal)


def relative(value, reference):
    return np.max(np.abs(value - reference)) / np.max(np.abs(reference))


def stream(seed, count, n_out=3, d=4):
    """Hyperparameters and samples of a smooth target on a wandering path: points come and go.
    Short length scales and noise 0.05-0.1 keep α well conditioned: on the learner's data
    (noise ~1e-6 σ_f²) reordering one sum of the old compiled update already changed α by 1e-6
    after 1000 updates, which no comparison to 1e-10 can survive."""
    rng = np.random.default_rng(seed)
    hyperparameters = Hyperparameters(rng.uniform(0.4, 1.0, (n_out, d)), rng.uniform(0.5, 2.0, n_out),
                                      rng.uniform(0.05, 0.1, n_out))
    centre = np.cumsum(rng.normal(scale=0.05, size=(count, d)), axis=0)
    inputs = np.tanh(centre) + 0.3 * rng.normal(size=(count, d))
    outputs = np.sin(inputs @ rng.normal(size=(d, n_out))) + 0.05 * rng.normal(size=(count, n_out))
    outputs[count // 2:] += 0.5             # a change: forgetting has work to do
    return hyperparameters, inputs, outputs, rng.uniform(-1.0, 1.0, (50, d))


def test_updates_through_capacity_match_the_dense_reference_to_round_off():
    """3000 updates at capacity 40: adds, removals (of the new point too), directional
    forgetting and refactors every 60 changes; α, P, C and predictions agree to ~1e-10."""
    config = SparseConfig(capacity=40, novelty_threshold=0.1, forgetting_rate=3e-3,
                          refactor_interval=60)
    hyperparameters, inputs, outputs, queries = stream(0, 3000)
    model, reference = SparseOnlineGP(hyperparameters, config), DenseReference(hyperparameters, config)
    actions, refactors = set(), 0
    for x, y in zip(inputs, outputs):
        result = model.update(x, y)
        residual, added, removed = reference.update(x, y)
        expected = ('absorbed' if removed == added else 'replaced') if removed >= 0 else (
            'added' if added >= 0 else 'absorbed')
        assert result.action == expected
        np.testing.assert_allclose(result.residual, residual, rtol=0, atol=1e-11)
        actions.add((added >= 0, removed >= 0, removed == added))
        refactors += reference.changes == 0 and (added >= 0 or removed >= 0)
    assert actions == {(False, False, True), (True, False, False), (True, True, False),
                       (True, True, True)}
    assert refactors > 20 and model.size == config.capacity
    state = model.state()
    m = config.capacity + 1
    np.testing.assert_array_equal(state['active'], reference.active)
    assert relative(state['stack'][:, 2 * m], reference.alpha) < 1e-10
    assert relative(state['stack'][:, :m], reference.P) < 1e-10
    assert relative(state['stack'][:, m:2 * m], reference.C) < 1e-10
    mean, variance = model.predict_batch(queries, return_variance=True)
    reference_mean, reference_variance = reference.predict(queries)
    assert relative(mean, reference_mean) < 1e-10
    assert relative(variance, reference_variance) < 1e-10
    single_mean, single_variance = model.predict(queries[0], return_variance=True)
    assert relative(single_mean, reference_mean[0]) < 1e-10
    assert relative(single_variance, reference_variance[0]) < 1e-10


def test_reading_the_model_between_updates_changes_no_later_bit():
    """Variances, state and refactor settle the deferred changes of P and C early, with the
    arithmetic the next update would use: the model goes on as one never read."""
    config = SparseConfig(capacity=30, novelty_threshold=0.05, refactor_interval=40)
    hyperparameters, inputs, outputs, queries = stream(1, 1500)
    read, unread = SparseOnlineGP(hyperparameters, config), SparseOnlineGP(hyperparameters, config)
    for step, (x, y) in enumerate(zip(inputs, outputs)):
        for model in (read, unread):
            model.update(x, y)
        if step % 3 == 0:
            read.predict(queries[step % 50], return_variance=True)
        if step % 7 == 0:
            read.state()
        if step % 11 == 0:
            read.predict_batch(queries[:5], return_variance=True)
    for key, value in unread.state().items():
        np.testing.assert_array_equal(read.state()[key], value)
    np.testing.assert_array_equal(read.predict_batch(queries, True)[1],
                                  unread.predict_batch(queries, True)[1])


def test_a_state_with_full_matrices_loads_from_their_upper_triangles():
    """``stack`` holds P and C in full (the layout of files before the packing): the loaded
    model reads their upper triangles, and writes them back symmetric."""
    config = SparseConfig(capacity=20)
    hyperparameters, inputs, outputs, queries = stream(2, 200)
    model = SparseOnlineGP(hyperparameters, config)
    for x, y in zip(inputs, outputs):
        model.update(x, y)
    state = model.state()
    m = config.capacity + 1
    for block in (slice(0, m), slice(m, 2 * m)):
        np.testing.assert_array_equal(state['stack'][:, block], np.swapaxes(state['stack'][:, block], 1, 2))
    skewed = dict(state, stack=state['stack'].copy())
    lower = np.tril(np.ones((m, m), dtype=bool), -1)
    skewed['stack'][:, :m][:, lower] *= 1.0 + 1e-9            # round-off of an older model
    loaded = SparseOnlineGP.from_state(hyperparameters, config, skewed)
    for key, value in state.items():
        np.testing.assert_array_equal(loaded.state()[key], value)
    np.testing.assert_array_equal(loaded.predict_batch(queries, True)[1],
                                  model.predict_batch(queries, True)[1])
