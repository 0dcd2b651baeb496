"""The learned compensation f(q, q̇, q̈) of eq. (10) as the controller evaluates it (eq. 13, mean).

    f(x) = s_y ⊙ Σ_t μ_t(φ(x))

φ the GP's inputs (:mod:`.features`), μ_t the kernel expansions of the model (:mod:`.expansion`;
one for a sparse or exact GP, two for a residual model, summed in order) and s_y the output scales.
A :class:`PosteriorMean` is an immutable snapshot of what an :class:`~fl_learning.gp.OnlineLearner`
predicts (:meth:`~fl_learning.gp.OnlineLearner.posterior_mean`): the learner keeps learning
beside the control path and hands the controller a new snapshot now and then
(fl_learning.learning); evaluating one costs O(M d), whatever the learner's own state costs.
Units: q [rad], q̇ [rad/s], q̈ [rad/s²] in; N m out.
"""

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from .expansion import KernelExpansion
from .features import InputFeatures


@dataclass(frozen=True)
class PosteriorMean:
    """f of the module docstring; no terms predicts zero (nothing learned yet).

    :raises ValueError: if a term's outputs or input dimension do not fit the features.
    """

    features: InputFeatures
    terms: Tuple[KernelExpansion, ...] = ()

    def __post_init__(self) -> None:
        n, d = self.features.n_joints, self.features.dim
        for index, term in enumerate(self.terms):
            if (term.n_out, term.dim) != (n, d):
                raise ValueError(f'term {index} is for {term.n_out} outputs on R^{term.dim}, the '
                                 f'features give {n} outputs on R^{d}')
        object.__setattr__(self, 'terms', tuple(self.terms))
        object.__setattr__(self, '_query', np.empty(3 * n))

    @property
    def n_joints(self) -> int:
        return self.features.n_joints

    @property
    def points(self) -> int:
        """Points over all terms (the cost of one evaluation is proportional to it)."""
        return sum(term.size for term in self.terms)

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """f(q, q̇, q̈) (n,) [N m].

        :raises ValueError: on wrong shapes or non-finite values.
        """
        n = self.n_joints
        for name, value in (('q', q), ('qd', qd), ('qdd', qdd)):
            if np.shape(value) != (n,):
                raise ValueError(f'{name} must have shape ({n},), got {np.shape(value)}')
        query = self._query
        query[:n], query[n:2 * n], query[2 * n:] = q, qd, qdd
        if not np.isfinite(query).all():
            raise ValueError(f'(q, qd, qdd) must be finite, got {query.tolist()}')
        inputs = np.ascontiguousarray(self.features(query))
        mean = np.zeros(n)
        for term in self.terms:
            term.add_mean(inputs, mean)
        return self.features.normalization.mean_to_outputs(mean)
