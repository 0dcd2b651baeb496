"""Exact GP regression with incremental Cholesky updates (the paper's method, eq. 22).

Per joint j, with all N samples (X, y_j) and K_y = K_j(X, X) + σ_n,j² I = L_j L_jᵀ::

    μ_j(x) = k_j(X, x)ᵀ K_y⁻¹ y_j,    σ_j²(x) = k_j(x, x) - |L_j⁻¹ k_j(X, x)|²

A new sample (x, y) appends one row to every L_j (rank-one Cholesky append, O(N²))::

    l = L⁻¹ k(X, x),   d = sqrt(k(x, x) + σ_n² - lᵀl),   L ← [[L, 0], [lᵀ, d]]

and w = L⁻¹ y grows by one entry, (y - lᵀw) / d. The weights α = L⁻ᵀ w for the O(N) mean are
recomputed (O(N²)) on the first prediction after an update. Cost and memory grow without bound
(memory n_out N² doubles), hence ``capacity``; this is the reference for the sparse model.
"""

from dataclasses import dataclass
from typing import Dict, Tuple, Union

import numpy as np
from scipy.linalg import solve_triangular

from .expansion import KernelExpansion
from .hyperparameters import Hyperparameters
from .kernel import SquaredExponentialARD
from .samples import ADDED, UpdateResult, check_batch, check_query, rejected, sample_problem

#: Initial buffer size; buffers double up to ``capacity``.
_INITIAL_ROWS = 256
#: Smallest Cholesky pivot², relative to σ_f² + σ_n² (guards against round-off).
_MIN_PIVOT = 1e-12


@dataclass(frozen=True)
class ExactConfig:
    """:param capacity: most samples kept; later samples are rejected (memory n_out N² × 8 B)."""

    capacity: int = 4000

    def __post_init__(self) -> None:
        if self.capacity < 1:
            raise ValueError(f'capacity must be >= 1, got {self.capacity}')


class ExactGP:
    """Exact GP on every sample, for n_out outputs on R^d inputs."""

    def __init__(self, hyperparameters: Hyperparameters, config: ExactConfig = ExactConfig()):
        self.config = config
        self.hyperparameters = hyperparameters
        self.kernel = SquaredExponentialARD(hyperparameters)
        self._signal = self.kernel.signal_variance
        self._noise = np.array(hyperparameters.noise_variance)
        self._size = 0
        rows = min(_INITIAL_ROWS, config.capacity)
        self._inputs = np.zeros((rows, self.dim))
        self._factor = np.zeros((self.n_out, rows, rows))   # L per joint, lower triangular
        self._whitened = np.zeros((self.n_out, rows))       # w = L⁻¹ y
        self._alpha = np.zeros((self.n_out, 0))
        self._alpha_stale = False

    @property
    def n_out(self) -> int:
        return self.hyperparameters.n_out

    @property
    def dim(self) -> int:
        return self.hyperparameters.dim

    @property
    def size(self) -> int:
        """Number of samples N."""
        return self._size

    @property
    def capacity(self) -> int:
        return self.config.capacity

    def predict(self, x: np.ndarray, return_variance: bool = False
                ) -> Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
        """Posterior mean (n_out,) and, on request, the variance of f(x) (n_out,)."""
        x = check_query(x, self.dim)
        k = self.kernel.cross(self._inputs[:self._size], x)
        mean = np.einsum('nm,nm->n', k, self._weights())
        if not return_variance:
            return mean
        whitened = self._solve_factor(k)
        return mean, np.clip(self._signal - np.einsum('nm,nm->n', whitened, whitened),
                             0.0, self._signal)

    def predict_batch(self, inputs: np.ndarray, return_variance: bool = False
                      ) -> Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
        """:meth:`predict` for N inputs (N, d): mean (N, n_out) [and variance (N, n_out)]."""
        inputs = check_batch(inputs, self.dim)
        k = self.kernel.matrix(self._inputs[:self._size], inputs)      # (n, N_train, N)
        mean = np.einsum('nmb,nm->bn', k, self._weights())
        if not return_variance:
            return mean
        whitened = self._solve_factor(k)
        variance = self._signal[:, None] - np.einsum('nmb,nmb->nb', whitened, whitened)
        return mean, np.clip(variance.T, 0.0, self._signal)

    def expansions(self) -> Tuple[KernelExpansion]:
        """The mean as one kernel expansion over the training inputs, α = K_y⁻¹ y (copies)."""
        return (KernelExpansion(self.hyperparameters.length_scales, self._signal,
                                self._inputs[:self._size], self._weights()),)

    def update(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        """Append one sample (O(N²)); rejected with a reason if invalid or at capacity."""
        problem = sample_problem(x, y, self.dim, self.n_out)
        if problem:
            return rejected(problem)
        return self._absorb(np.asarray(x, dtype=float), np.asarray(y, dtype=float))

    def _absorb(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        n = self._size
        if n >= self.capacity:
            return rejected(f'exact GP is full ({self.capacity} samples)')
        if n == len(self._inputs):
            self._grow()
        k = self.kernel.cross(self._inputs[:n], x)
        row = self._solve_factor(k)
        total = self._signal + self._noise
        pivot = np.sqrt(np.maximum(total - np.einsum('nm,nm->n', row, row), _MIN_PIVOT * total))
        whitened = self._whitened[:, :n]
        residual = y - np.einsum('nm,nm->n', row, whitened)
        self._factor[:, n, :n] = row
        self._factor[:, n, n] = pivot
        self._whitened[:, n] = residual / pivot
        self._inputs[n] = x
        self._size = n + 1
        self._alpha_stale = True
        return UpdateResult(True, ADDED, '', residual)

    def _solve_factor(self, rhs: np.ndarray) -> np.ndarray:
        """L_j⁻¹ rhs_j for every joint; rhs (n, N) or (n, N, B)."""
        n = self._size
        if n == 0:
            return rhs
        return np.stack([solve_triangular(self._factor[j, :n, :n], rhs[j], lower=True,
                                          check_finite=False) for j in range(self.n_out)])

    def _weights(self) -> np.ndarray:
        """α = L⁻ᵀ w (n, N), recomputed after updates."""
        if self._alpha_stale:
            n = self._size
            self._alpha = np.stack([
                solve_triangular(self._factor[j, :n, :n], self._whitened[j, :n], lower=True,
                                 trans='T', check_finite=False) for j in range(self.n_out)])
            self._alpha_stale = False
        return self._alpha

    def _grow(self) -> None:
        n = self._size
        rows = min(2 * len(self._inputs), self.capacity)
        inputs, factor, whitened = (np.zeros((rows, self.dim)),
                                    np.zeros((self.n_out, rows, rows)), np.zeros((self.n_out, rows)))
        inputs[:n] = self._inputs[:n]
        factor[:, :n, :n] = self._factor[:, :n, :n]
        whitened[:, :n] = self._whitened[:, :n]
        self._inputs, self._factor, self._whitened = inputs, factor, whitened

    def state(self) -> Dict[str, np.ndarray]:
        """Everything that defines the model besides hyperparameters and config (copies)."""
        n = self._size
        return {'inputs': self._inputs[:n].copy(), 'factor': self._factor[:, :n, :n].copy(),
                'whitened': self._whitened[:, :n].copy()}

    @classmethod
    def from_state(cls, hyperparameters: Hyperparameters, config: ExactConfig,
                   state: Dict[str, np.ndarray]) -> 'ExactGP':
        """Inverse of :meth:`state`; ValueError if the arrays do not fit."""
        model = cls(hyperparameters, config)
        inputs = np.asarray(state['inputs'], dtype=float)
        n = len(inputs)
        expected = {'inputs': (n, model.dim), 'factor': (model.n_out, n, n),
                    'whitened': (model.n_out, n)}
        for name, shape in expected.items():
            if np.shape(state[name]) != shape:
                raise ValueError(f'state {name!r} has shape {np.shape(state[name])}, expected {shape}')
        if n > config.capacity:
            raise ValueError(f'state has {n} samples, capacity {config.capacity}')
        while len(model._inputs) < n:
            model._grow()
        model._inputs[:n] = inputs
        model._factor[:, :n, :n] = state['factor']
        model._whitened[:, :n] = state['whitened']
        model._size = n
        model._alpha_stale = True
        return model
