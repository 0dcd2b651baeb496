"""ExactGP and SparseOnlineGP: agreement with each other and with scikit-learn, boundedness,
adaptation, robustness to bad and degenerate samples, determinism."""

import pickle
import subprocess
import sys

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from threadpoolctl import threadpool_limits

from fl_learning.gp import ExactGP, Hyperparameters, SparseConfig, SparseOnlineGP


@pytest.fixture(autouse=True)
def single_blas_thread():
    with threadpool_limits(1):
        yield


def problem(seed, n_out, d, samples, length_scales=(0.5, 2.0), queries=40):
    """Random hyperparameters, a smooth target with noise, training and query inputs."""
    rng = np.random.default_rng(seed)
    hyperparameters = Hyperparameters(rng.uniform(*length_scales, (n_out, d)),
                                      rng.uniform(0.5, 2.0, n_out),
                                      rng.uniform(0.01, 0.1, n_out))
    inputs = rng.uniform(-1.0, 1.0, (samples, d))
    directions = rng.normal(size=(d, n_out))
    outputs = np.sin(inputs @ directions) + 0.1 * rng.normal(size=(samples, n_out))
    return hyperparameters, inputs, outputs, rng.uniform(-1.0, 1.0, (queries, d))


def train(model, inputs, outputs):
    for x, y in zip(inputs, outputs):
        result = model.update(x, y)
        assert result.accepted, result.reason
    return model


def relative_error(value, reference):
    return np.max(np.abs(value - reference)) / np.max(np.abs(reference))


def sklearn_prediction(hyperparameters, inputs, outputs, queries):
    """Per-joint GaussianProcessRegressor, fixed hyperparameters: mean and latent variance."""
    means, variances = [], []
    for j in range(hyperparameters.n_out):
        kernel = (ConstantKernel(hyperparameters.signal_variance[j], 'fixed')
                  * RBF(hyperparameters.length_scales[j], 'fixed')
                  + WhiteKernel(hyperparameters.noise_variance[j], 'fixed'))
        regressor = GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None)
        mean, std = regressor.fit(inputs, outputs[:, j]).predict(queries, return_std=True)
        means.append(mean)
        variances.append(std**2 - hyperparameters.noise_variance[j])   # sklearn adds the noise
    return np.array(means).T, np.array(variances).T


#: (n_out, d, samples, length-scale range): the iiwa's dimensions, and a small input space.
CASES = [(7, 21, 300, (0.5, 2.0)), (2, 3, 60, (0.1, 0.3))]
#: Exact inducing values (D → 0) and every sample an inducing point: the sparse model is the
#: exact GP. Points are well separated at these length scales (for nearly dependent points the
#: pivot floor turns them into slightly noisy inducing values, by design).
EXACT_SPARSE = dict(novelty_threshold=0.0, forgetting_rate=0.0, jitter=1e-12)


@pytest.mark.parametrize('n_out, d, samples, length_scales', CASES)
def test_exact_and_sparse_match_sklearn(n_out, d, samples, length_scales):
    hyperparameters, inputs, outputs, queries = problem(0, n_out, d, samples, length_scales)
    reference_mean, reference_variance = sklearn_prediction(hyperparameters, inputs, outputs, queries)
    exact = train(ExactGP(hyperparameters), inputs, outputs)
    sparse = train(SparseOnlineGP(hyperparameters,
                                  SparseConfig(capacity=samples, **EXACT_SPARSE)),
                   inputs, outputs)
    assert exact.size == sparse.size == samples
    for model in (exact, sparse):
        mean, variance = model.predict_batch(queries, return_variance=True)
        assert relative_error(mean, reference_mean) <= 1e-6
        assert relative_error(variance, reference_variance) <= 1e-6


@pytest.mark.parametrize('n_out, d, samples, length_scales', CASES)
def test_sparse_with_every_point_equals_exact(n_out, d, samples, length_scales):
    hyperparameters, inputs, outputs, queries = problem(1, n_out, d, samples, length_scales)
    exact = train(ExactGP(hyperparameters), inputs, outputs)
    sparse = train(SparseOnlineGP(hyperparameters, SparseConfig(capacity=samples, **EXACT_SPARSE)),
                   inputs, outputs)
    exact_mean, exact_variance = exact.predict_batch(queries, return_variance=True)
    sparse_mean, sparse_variance = sparse.predict_batch(queries, return_variance=True)
    assert relative_error(sparse_mean, exact_mean) <= 1e-8
    assert relative_error(sparse_variance, exact_variance) <= 1e-8
    # One query at a time gives the batch answer.
    for model, mean, variance in ((exact, exact_mean, exact_variance),
                                  (sparse, sparse_mean, sparse_variance)):
        single_mean, single_variance = model.predict(queries[3], return_variance=True)
        np.testing.assert_allclose(single_mean, mean[3], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(single_variance, variance[3], rtol=1e-10, atol=1e-14)
        np.testing.assert_array_equal(model.predict(queries[3]), single_mean)
    # The default jitter (inducing values with noise 1e-6 σ_f²) costs little accuracy.
    default = train(SparseOnlineGP(hyperparameters, SparseConfig(
        capacity=samples, novelty_threshold=0.0, forgetting_rate=0.0)), inputs, outputs)
    assert relative_error(default.predict_batch(queries), exact_mean) <= 1e-4


def test_dense_nearly_dependent_inputs_stay_stable_and_close_to_exact():
    """600 random points in 2-D, every one made inducing: most are nearly dependent. The pivot
    floor and jitter keep P the inverse of K(Z, Z) + D and the answer close to the exact GP."""
    hyperparameters, inputs, outputs, queries = problem(8, 2, 2, 600)
    sparse = train(SparseOnlineGP(hyperparameters, SparseConfig(
        capacity=600, novelty_threshold=0.0, forgetting_rate=0.0)), inputs, outputs)
    assert sparse.size == 600
    assert projection_error(sparse) < 1e-4
    exact = train(ExactGP(hyperparameters), inputs, outputs)
    assert relative_error(sparse.predict_batch(queries), exact.predict_batch(queries)) < 1e-2


def projection_error(model):
    """max |P (K(Z, Z) + D) - I| over joints: how far the updated P is from the inverse."""
    state = model.state()
    active = state['active']
    slots, size = len(active), int(active.sum())
    gram = model.kernel.matrix(state['inputs'][active], state['inputs'][active])
    gram += state['inducing_noise'][:, active][:, :, None] * np.eye(size)
    projection = state['stack'][:, :slots, :slots][:, active][:, :, active]
    return np.max(np.abs(projection @ gram - np.eye(size)))


def test_update_residual_is_the_prediction_error_before_the_update():
    hyperparameters, inputs, outputs, _ = problem(2, 3, 4, 30)
    for model in (ExactGP(hyperparameters), SparseOnlineGP(hyperparameters)):
        train(model, inputs[:-1], outputs[:-1])
        before = model.predict(inputs[-1])
        result = model.update(inputs[-1], outputs[-1])
        np.testing.assert_allclose(result.residual, outputs[-1] - before, rtol=1e-10, atol=1e-12)


def test_active_set_stays_bounded_and_numerically_healthy_over_100000_insertions():
    """Random inputs (every one novel): each update adds a point and removes the least useful.
    The per-update work is on fixed-size arrays, so its cost cannot grow (timing: bench gp)."""
    n_out, d, capacity = 7, 21, 40
    rng = np.random.default_rng(3)
    hyperparameters = Hyperparameters(rng.uniform(0.5, 2.0, (n_out, d)), np.ones(n_out),
                                      np.full(n_out, 0.01))
    model = SparseOnlineGP(hyperparameters, SparseConfig(capacity=capacity, forgetting_rate=1e-3))
    shapes = [array.shape for array in model.state().values()]
    directions = rng.normal(size=(d, n_out))
    largest = 0
    actions = set()
    for _ in range(100_000):
        x = rng.uniform(-1.0, 1.0, d)
        result = model.update(x, np.sin(x @ directions))
        largest = max(largest, model.size)
        actions.add(result.action)
    assert largest == capacity == model.size
    assert actions == {'added', 'absorbed', 'replaced'}
    assert [array.shape for array in model.state().values()] == shapes
    # P is still the inverse of K(Z, Z) + D after ~400 rebuilds and 1e5 rank-one updates.
    assert projection_error(model) < 1e-8
    mean, variance = model.predict_batch(rng.uniform(-1.0, 1.0, (100, d)), return_variance=True)
    assert np.isfinite(mean).all() and np.all((variance >= 0.0) & (variance <= 1.0))


def step_change_errors(forgetting_rate, periods=12, period=8000):
    """RMS residual (prediction before absorbing) per period of a periodic input path, 8000
    samples a period (the paper's task at 1 kHz has 20,000); after half the periods the target
    gains an offset and a scale change (a payload is attached)."""
    n_out, d = 2, 3
    hyperparameters = Hyperparameters(np.full((n_out, d), 0.5), np.ones(n_out), np.full(n_out, 1e-4))
    model = SparseOnlineGP(hyperparameters, SparseConfig(capacity=60, forgetting_rate=forgetting_rate))
    phase = 2 * np.pi * np.arange(periods * period) / period
    inputs = 0.8 * np.stack([np.sin(phase), np.cos(phase), np.sin(2 * phase)], axis=1)
    residuals = []
    for step, x in enumerate(inputs):
        target = np.array([np.sin(2 * x[0]) + x[1], np.cos(3 * x[2]) * x[0]])
        if step >= periods // 2 * period:
            target = 1.5 * target + np.array([0.7, -0.5])
        residuals.append(model.update(x, target).residual)
    return np.sqrt(np.mean(np.square(residuals).reshape(periods, -1), axis=1))


def test_forgetting_recovers_after_a_step_change_and_costs_little_before():
    """Before the change the residual RMS falls to ~1e-4 (target RMS ~0.8); the change raises it
    ~5000-fold. With the default directional forgetting it falls about twofold per period after
    the change, without forgetting ~10 % per period. (It does not regain the pre-change 1e-4
    within 6 periods: the decay slows below ~1e-3, see the report of issue 4.)"""
    default = step_change_errors(SparseConfig().forgetting_rate)
    without = step_change_errors(0.0)
    before, just_after, settled = default[5], default[6], default[11]
    assert before < 2e-4 and without[5] < 3e-4
    assert just_after > 1000 * before
    assert np.all(np.diff(default[6:]) < 0)
    assert settled < 0.05 * just_after
    assert settled < 0.1 * without[11]


@pytest.mark.parametrize('model_class', [ExactGP, SparseOnlineGP])
def test_invalid_samples_are_rejected_with_a_reason_and_change_nothing(model_class):
    hyperparameters, inputs, outputs, queries = problem(4, 2, 3, 20)
    model = train(model_class(hyperparameters), inputs, outputs)
    before = model.predict_batch(queries)
    size = model.size
    bad = [(np.array([np.nan, 0.0, 0.0]), np.zeros(2), 'x is not finite'),
           (np.zeros(3), np.array([0.0, np.inf]), 'y is not finite'),
           (np.zeros(4), np.zeros(2), 'x must have shape (3,)'),
           (np.zeros(3), np.zeros(3), 'y must have shape (2,)')]
    for x, y, reason in bad:
        result = model.update(x, y)
        assert (result.accepted, result.action) == (False, 'rejected')
        assert reason in result.reason
    assert model.size == size
    np.testing.assert_array_equal(model.predict_batch(queries), before)
    with pytest.raises(ValueError, match='finite'):
        model.predict(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match='shape'):
        model.predict(np.zeros(2))


def test_repeated_and_near_duplicate_inputs_stay_finite_and_fit_the_data():
    hyperparameters = Hyperparameters(np.full((2, 3), 0.3), np.ones(2), np.full(2, 1e-6))
    model = SparseOnlineGP(hyperparameters, SparseConfig(capacity=10))
    x = np.array([0.1, -0.2, 0.3])
    rng = np.random.default_rng(5)
    for _ in range(2000):
        model.update(x + 1e-9 * rng.normal(size=3), np.array([1.0, -2.0]))
    assert model.size == 1
    mean, variance = model.predict(x, return_variance=True)
    np.testing.assert_allclose(mean, [1.0, -2.0], atol=1e-6)
    assert np.all((variance >= 0.0) & (variance < 1e-5))   # ~ the jitter, 1e-6 σ_f²


def test_no_data_gives_the_prior():
    hyperparameters = Hyperparameters.default(3, 4)
    for model in (ExactGP(hyperparameters), SparseOnlineGP(hyperparameters)):
        mean, variance = model.predict(np.zeros(4), return_variance=True)
        np.testing.assert_array_equal(mean, np.zeros(3))
        np.testing.assert_array_equal(variance, hyperparameters.signal_variance)


def test_exact_gp_rejects_samples_beyond_its_capacity():
    from fl_learning.gp import ExactConfig
    hyperparameters, inputs, outputs, _ = problem(6, 1, 2, 5)
    model = train(ExactGP(hyperparameters, ExactConfig(capacity=4)), inputs[:4], outputs[:4])
    result = model.update(inputs[4], outputs[4])
    assert not result.accepted and 'full' in result.reason


@pytest.mark.parametrize('model_class', [ExactGP, SparseOnlineGP])
def test_same_samples_in_the_same_order_give_bit_identical_models(model_class):
    hyperparameters, inputs, outputs, queries = problem(7, 7, 21, 400)
    config = {SparseOnlineGP: (SparseConfig(capacity=50),), ExactGP: ()}[model_class]
    first, second = (train(model_class(hyperparameters, *config), inputs, outputs) for _ in range(2))
    np.testing.assert_array_equal(first.predict_batch(queries, True)[1],
                                  second.predict_batch(queries, True)[1])
    for key, value in first.state().items():
        np.testing.assert_array_equal(value, second.state()[key])


@pytest.mark.parametrize('model_class', [ExactGP, SparseOnlineGP])
def test_a_pickled_model_keeps_learning_bit_for_bit(model_class):
    """Fits run in a worker process: the model comes back pickled and must go on exactly as the
    original (the sparse model's views into its stacked arrays must survive the round trip)."""
    hyperparameters, inputs, outputs, queries = problem(8, 7, 21, 300)
    config = {SparseOnlineGP: (SparseConfig(capacity=50),), ExactGP: ()}[model_class]
    original = train(model_class(hyperparameters, *config), inputs[:200], outputs[:200])
    copy = pickle.loads(pickle.dumps(original))
    for model in (original, copy):
        train(model, inputs[200:], outputs[200:])
    np.testing.assert_array_equal(original.predict_batch(queries, True)[1],
                                  copy.predict_batch(queries, True)[1])


def test_after_warm_up_no_argument_compiles_another_specialisation():
    """A new numba specialisation would compile for ~10 s inside the 1 kHz loop: strided,
    integer or list inputs and integer settings must reach the loops converted, for one output
    and for several."""
    from fl_learning.gp import kernel, sparse, warm_up
    warm_up()
    compiled = [len(f.signatures) for f in (sparse._absorb, kernel.covariances,
                                            kernel._weighted_sum)]
    for n_out in (1, 3):
        hyperparameters, inputs, outputs, queries = problem(9, n_out, 4, 30)
        model = SparseOnlineGP(hyperparameters, SparseConfig(capacity=5, novelty_threshold=0,
                                                             forgetting_rate=0))
        for x, y in zip(np.asfortranarray(inputs), np.asfortranarray(outputs)):
            assert model.update(x[::1], y).accepted
        assert model.update(inputs[0].tolist(), np.rint(outputs[0]).astype(int)).accepted
        model.predict(queries[::2, 0].repeat(2)[:4])
        model.predict(np.asfortranarray(queries)[0])
        model.predict(np.rint(queries[0]).astype(int).tolist())
    assert [len(f.signatures) for f in (sparse._absorb, kernel.covariances,
                                        kernel._weighted_sum)] == compiled


def test_warm_up_compiles_one_specialisation_of_each_loop_in_a_new_process():
    # a process of its own: tests before this one in the same process may have compiled others
    count = ('from fl_learning.gp import kernel, sparse, warm_up; warm_up(); '
             'print([len(f.signatures) for f in (sparse._absorb, kernel.covariances)])')
    out = subprocess.run([sys.executable, '-c', count], capture_output=True, text=True,
                         check=True)
    assert out.stdout.split('\n')[-2] == '[1, 1]', out.stdout


def test_invalid_configurations_are_refused():
    for bad in (dict(capacity=0), dict(novelty_threshold=1.0), dict(forgetting_rate=-0.1),
                dict(jitter=1e-13), dict(refactor_interval=0)):
        with pytest.raises(ValueError):
            SparseConfig(**bad)
    with pytest.raises(ValueError, match='> 0'):
        Hyperparameters(np.ones((2, 3)), np.array([1.0, 0.0]), np.ones(2))
    with pytest.raises(ValueError, match='shape'):
        Hyperparameters(np.ones((2, 3)), np.ones(3), np.ones(2))
