"""The posterior mean the controller evaluates (KernelExpansion, InputFeatures, PosteriorMean)
predicts what the learner predicts: to the bit for the sparse and residual models, to round-off
for the exact GP (whose own mean sums in another order)."""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from fl_learning.gp import (ExactConfig, Hyperparameters, InputFeatures, KernelExpansion,
                            LearnerConfig, Normalization, OnlineLearner, PosteriorMean,
                            SparseConfig)

N = 3
SCALES = np.array([2.0, 2.0, 2.0, 1.5, 1.5, 1.5, 10.0, 10.0, 10.0])


@pytest.fixture(autouse=True)
def single_blas_thread():
    with threadpool_limits(1):
        yield


def trained(kind: str, count: int = 300, change_at: int = 0, **changes) -> OnlineLearner:
    config = LearnerConfig(model=kind, sparse=SparseConfig(capacity=60), exact=ExactConfig(400),
                           first_fit_after=0, velocity_feature_width=0.1, **changes)
    learner = OnlineLearner(N, SCALES, config, output_scales=np.array([5.0, 2.0, 1.0]))
    rng = np.random.default_rng(1)
    for i in range(count):
        if change_at and i == change_at // 2:
            learner.fit_now()   # arms the change detector
        x = rng.normal(size=3 * N)
        y = np.sin(x[:N]) + 0.5 * x[N:2 * N] + (20.0 if change_at and i >= change_at else 0.0)
        learner.absorb(x, y)
    return learner


def queries(count=200, seed=2):
    return np.random.default_rng(seed).normal(size=(count, 3 * N))


@pytest.mark.parametrize('kind', ['sparse', 'exact'])
def test_the_snapshot_predicts_what_the_learner_predicts(kind):
    learner = trained(kind)
    mean = learner.posterior_mean()
    assert mean.points == learner.model.size > 0
    got = np.array([mean.predict(x[:N], x[N:2 * N], x[2 * N:]) for x in queries()])
    want = np.array([learner.predict(x[:N], x[N:2 * N], x[2 * N:]) for x in queries()])
    if kind == 'sparse':
        np.testing.assert_array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    assert np.abs(want).max() > 0.1


def test_a_residual_model_is_its_base_and_delta_summed_in_order():
    learner = trained('sparse', count=600, change_at=300, change_ratio=2.0, change_samples=50,
                      change_response='residual')
    assert learner.counters.changes >= 1
    mean = learner.posterior_mean()
    assert len(mean.terms) == 2
    for x in queries(50):
        np.testing.assert_array_equal(mean.predict(x[:N], x[N:2 * N], x[2 * N:]),
                                      learner.predict(x[:N], x[N:2 * N], x[2 * N:]))


def test_the_snapshot_does_not_follow_later_learning():
    learner = trained('sparse')
    mean = learner.posterior_mean()
    x = queries(1)[0]
    before = mean.predict(x[:N], x[N:2 * N], x[2 * N:])
    learner.absorb(x, np.full(N, 50.0))
    np.testing.assert_array_equal(mean.predict(x[:N], x[N:2 * N], x[2 * N:]), before)
    assert not np.array_equal(learner.predict(x[:N], x[N:2 * N], x[2 * N:]), before)


def test_nothing_learnt_predicts_zero_and_bad_queries_are_refused():
    features = InputFeatures(Normalization(SCALES, np.ones(N)), 0.1)
    mean = PosteriorMean(features)
    np.testing.assert_array_equal(mean.predict(np.ones(N), np.ones(N), np.ones(N)), np.zeros(N))
    with pytest.raises(ValueError, match='finite'):
        mean.predict(np.array([np.nan, 0.0, 0.0]), np.zeros(N), np.zeros(N))
    with pytest.raises(ValueError, match='shape'):
        mean.predict(np.zeros(N + 1), np.zeros(N), np.zeros(N))


def test_the_features_are_the_scaled_inputs_and_the_friction_features():
    features = InputFeatures(Normalization(SCALES, np.ones(N)), 0.1)
    x = queries(1)[0]
    np.testing.assert_array_equal(features(x), np.concatenate([x * (1.0 / SCALES), np.tanh(x[N:2 * N] * (1.0 / 0.1))]))
    assert features.dim == 4 * N and InputFeatures(features.normalization).dim == 3 * N
    with pytest.raises(ValueError, match='velocity_feature_width'):
        InputFeatures(features.normalization, -1.0)


def test_inconsistent_expansions_are_refused():
    hyper = Hyperparameters.default(N, 4 * N)
    good = KernelExpansion(hyper.length_scales, hyper.signal_variance, np.zeros((5, 4 * N)),
                           np.zeros((N, 5)))
    assert good.size == 5 and not good.points.flags.writeable
    with pytest.raises(ValueError, match='weights must have shape'):
        KernelExpansion(hyper.length_scales, hyper.signal_variance, np.zeros((5, 4 * N)),
                        np.zeros((N, 4)))
    with pytest.raises(ValueError, match='points must have shape'):
        KernelExpansion(hyper.length_scales, hyper.signal_variance, np.zeros((5, 3)),
                        np.zeros((N, 5)))
    with pytest.raises(ValueError, match='finite'):
        KernelExpansion(hyper.length_scales, hyper.signal_variance,
                        np.full((1, 4 * N), np.inf), np.zeros((N, 1)))
    with pytest.raises(ValueError, match='> 0'):
        KernelExpansion(-hyper.length_scales, hyper.signal_variance, np.zeros((0, 4 * N)),
                        np.zeros((N, 0)))
    features = InputFeatures(Normalization(SCALES, np.ones(N)))   # 3N inputs, the term has 4N
    with pytest.raises(ValueError, match='term 0'):
        PosteriorMean(features, (good,))
