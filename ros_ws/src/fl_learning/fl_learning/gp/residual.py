"""A model of what changed: f(x) = f_base(x) + f_Δ(x), f_base frozen, f_Δ learning the difference.

After a change of the dynamics (a payload), what the learner knew still describes most of the
mismatch; the change adds a smooth term (the payload's gravity and inertia). Replacing the model
by one built on the samples since the change alone leaves it without data over most of the task
for seconds. Here the model in use becomes ``base`` and stops learning, and a new model of
the same kind learns the residual targets y − f_base(x), from few samples and with its own
hyperparameters: updates, predictions and variances are ``delta``'s, shifted by ``base``'s mean.
"""

from typing import Tuple, Union

import numpy as np

from .samples import UpdateResult

Prediction = Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]


class ResidualModel:
    """``base`` (any model, no longer updated) plus ``delta`` (learning); module docstring."""

    def __init__(self, base, delta) -> None:
        if (base.n_out, base.dim) != (delta.n_out, delta.dim):
            raise ValueError(f'base is for {base.n_out} outputs on R^{base.dim}, delta for '
                             f'{delta.n_out} on R^{delta.dim}')
        self.base = base
        self.delta = delta

    n_out = property(lambda self: self.delta.n_out)
    dim = property(lambda self: self.delta.dim)
    size = property(lambda self: self.delta.size)
    capacity = property(lambda self: self.delta.capacity)
    hyperparameters = property(lambda self: self.delta.hyperparameters)

    def predict(self, x: np.ndarray, return_variance: bool = False) -> Prediction:
        """f_base(x) + μ_Δ(x) (n_out,) and, on request, f_Δ's variance (n_out,)."""
        return self._sum('predict', x, return_variance)

    def predict_batch(self, inputs: np.ndarray, return_variance: bool = False) -> Prediction:
        """:meth:`predict` for N inputs (N, d)."""
        return self._sum('predict_batch', inputs, return_variance)

    def _sum(self, method: str, x: np.ndarray, return_variance: bool) -> Prediction:
        """``base``'s mean plus ``delta``'s prediction by the models' ``method``."""
        base = getattr(self.base, method)(x)
        delta = getattr(self.delta, method)(x, return_variance)
        return (base + delta[0], delta[1]) if return_variance else base + delta

    def expansions(self) -> tuple:
        """``base``'s kernel expansions, then ``delta``'s: their sum is the mean."""
        return self.base.expansions() + self.delta.expansions()

    def residual_targets(self, inputs: np.ndarray, outputs: np.ndarray) -> np.ndarray:
        """y − f_base(x) of N samples: what ``delta`` learns."""
        return outputs - self.base.predict_batch(inputs)

    def _absorb(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        """``delta`` learns y − f_base(x); the result's residual is y − f(x), as any model's."""
        return self.delta._absorb(x, y - self.base.predict(x))
