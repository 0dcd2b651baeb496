"""A GP's posterior mean as a kernel expansion: what predicting the mean needs, and nothing else.

Every model of this package predicts its mean (normalised units, per joint j) as

    μ_j(x̃) = Σ_m α_j,m k_j(z_m, x̃),     k_j(z, x̃) = σ_f,j² exp(-½ Σ_d (x̃_d - z_d)² / ℓ_j,d²)

over points z_m shared by the joints: the sparse GP's inducing inputs with α = P m
(:mod:`.sparse`), the exact GP's training inputs with α = K_y⁻¹ y (:mod:`.exact`). A
:class:`KernelExpansion` holds only (ℓ, σ_f², Z, α): O(M d) numbers, enough to evaluate the mean
in O(M d) and to send it to another process, where the learner's O(M²) state (P, C, the Cholesky
factor) is never needed. The learner hands the controller such expansions (fl_learning.learning);
a model made of several (a residual model, :mod:`.residual`) sums them in order.
"""

from dataclasses import dataclass

import numpy as np

from .hyperparameters import Hyperparameters
from .kernel import SquaredExponentialARD


@dataclass(frozen=True)
class KernelExpansion:
    """μ(x̃) = Σ_m α_m ⊙ k(z_m, x̃) for n outputs on R^d (module docstring); read-only arrays.

    :param length_scales: ℓ (n, d) > 0 [normalised input units].
    :param signal_variance: σ_f² (n,) > 0 [normalised output units²].
    :param points: Z (m, d), m ≥ 0, finite [normalised input units].
    :param weights: α (n, m), finite [normalised output units / σ_f²].
    :raises ValueError: on inconsistent shapes, or values that are not finite (or not > 0).
    """

    length_scales: np.ndarray
    signal_variance: np.ndarray
    points: np.ndarray
    weights: np.ndarray

    def __post_init__(self) -> None:
        # The kernel checks ℓ > 0 and σ_f² > 0 (Hyperparameters); noise plays no part in the mean.
        kernel = SquaredExponentialARD(Hyperparameters(
            self.length_scales, self.signal_variance, np.ones(np.shape(self.signal_variance))))
        n, d = kernel.n_out, kernel.dim
        points = np.array(self.points, dtype=float)
        weights = np.array(self.weights, dtype=float)
        if points.size == 0:
            points = points.reshape(0, d)
        if points.ndim != 2 or points.shape[1] != d:
            raise ValueError(f'points must have shape (m, {d}), got {points.shape}')
        if weights.shape != (n, len(points)):
            raise ValueError(f'weights must have shape ({n}, {len(points)}), got {weights.shape}')
        if not (np.isfinite(points).all() and np.isfinite(weights).all()):
            raise ValueError('points and weights must be finite')
        for name, value in (('points', points), ('weights', weights)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, 'length_scales', kernel.hyperparameters.length_scales)
        object.__setattr__(self, 'signal_variance', kernel.hyperparameters.signal_variance)
        object.__setattr__(self, '_kernel', kernel)
        object.__setattr__(self, '_work', kernel.workspace(len(points)))

    @property
    def n_out(self) -> int:
        return self.length_scales.shape[0]

    @property
    def dim(self) -> int:
        return self.length_scales.shape[1]

    @property
    def size(self) -> int:
        """m, the number of points."""
        return self.points.shape[0]

    def add_mean(self, x: np.ndarray, out: np.ndarray) -> None:
        """out += μ(x̃) for one input x̃ (d,) contiguous float; ValueError if x̃ is not finite.

        Not thread safe (it evaluates the kernel in a workspace of its own)."""
        mean = np.empty(self.n_out)
        if not self._kernel.weighted_sum(self.points, x, self.weights, mean, self._work):
            raise ValueError(f'x must be finite, got {x.tolist()}')
        out += mean
