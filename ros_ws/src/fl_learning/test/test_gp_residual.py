"""ResidualModel: a frozen base plus a model learning the difference (fl_learning.gp.residual)."""

import numpy as np
import pytest

from fl_learning.gp import ExactGP, Hyperparameters, SparseOnlineGP
from fl_learning.gp.residual import ResidualModel


def data(seed, count, shift=0.0):
    rng = np.random.default_rng(seed)
    inputs = rng.uniform(-1.0, 1.0, (count, 3))
    outputs = np.stack([np.sin(2 * inputs[:, 0]), inputs[:, 1] * inputs[:, 2]], axis=1) + shift
    return inputs, outputs


def trained(model, inputs, outputs):
    for x, y in zip(inputs, outputs):
        model._absorb(x, y)
    return model


def test_the_delta_learns_what_the_frozen_base_misses():
    hyperparameters = Hyperparameters.default(2, 3, length_scale=0.7, signal_variance=1.0,
                                                noise_variance=1e-4)
    inputs, outputs = data(0, 200)
    base = trained(ExactGP(hyperparameters), inputs, outputs)
    frozen = base.predict_batch(inputs)
    shifted = outputs + np.array([0.5, -0.3])       # the change: a smooth (constant) offset
    model = ResidualModel(base, SparseOnlineGP(hyperparameters))
    results = [model._absorb(x, y) for x, y in zip(inputs, shifted)]
    np.testing.assert_array_equal(base.predict_batch(inputs), frozen)      # never updated
    # the first residual is y − f(x) of the whole model: the offset itself
    np.testing.assert_allclose(results[0].residual, shifted[0] - frozen[0])
    queries, truth = data(1, 50, np.array([0.5, -0.3]))
    error = np.abs(model.predict_batch(queries) - truth).max()
    assert error < 0.05 < np.abs(base.predict_batch(queries) - truth).max()
    mean, variance = model.predict(queries[0], return_variance=True)
    np.testing.assert_allclose(mean, model.predict_batch(queries[:1])[0])
    np.testing.assert_array_equal(variance, model.delta.predict(queries[0], True)[1])
    np.testing.assert_allclose(model.residual_targets(inputs, shifted), shifted - frozen)
    assert (model.size, model.capacity, model.n_out, model.dim) == (
        model.delta.size, model.delta.capacity, 2, 3)


def test_a_base_and_delta_of_different_shapes_are_refused():
    two = Hyperparameters.default(2, 3, length_scale=1.0, signal_variance=1.0, noise_variance=0.01)
    one = Hyperparameters.default(1, 3, length_scale=1.0, signal_variance=1.0, noise_variance=0.01)
    with pytest.raises(ValueError, match='outputs'):
        ResidualModel(ExactGP(two), SparseOnlineGP(one))
