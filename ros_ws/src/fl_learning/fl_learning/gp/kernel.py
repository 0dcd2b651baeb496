"""Squared-exponential kernel with automatic relevance determination (ARD), one per joint.

For joint j (paper §4.1: "a squared exponential kernel is employed")::

    k_j(x, x') = σ_f,j² exp(-½ Σ_d (x_d - x'_d)² / ℓ_j,d²)

All joints share the inputs, so one evaluation against a set of points Z returns every joint's
covariances at once: ``exp(W (Z - x)²ᵀ + log σ_f²)`` with W = -1 / (2 ℓ²) of shape (n_out, d),
one small matrix product for all joints. Distances are formed as differences (not by expanding
the square), so a point's covariance with itself is σ_f² to the last bit of exp(log σ_f²).

One input against Z (:func:`covariances`, the 1 kHz path) is compiled by numba: as NumPy calls
it cost ~14 µs for M = 100, mostly call overhead. So is the kernel-weighted sum Σ_m k_j(z_m, x)
w_j,m that a GP's mean is (:meth:`SquaredExponentialARD.weighted_sum`), with the finiteness
check of x: one call instead of three.
"""

from typing import NamedTuple, Optional

import numba
import numpy as np

from .hyperparameters import Hyperparameters

#: Rows per block in :meth:`SquaredExponentialARD.matrix`, bounding its temporary to
#: about 2 MB per block for d = 21.
_BLOCK_ELEMENTS = 1 << 18


class SquaredExponentialARD:
    """The n_out kernels of one :class:`Hyperparameters`, precomputed for fast evaluation."""

    def __init__(self, hyperparameters: Hyperparameters):
        self.hyperparameters = hyperparameters
        n_out, d = hyperparameters.length_scales.shape
        #: σ_f², shape (n_out,).
        self.signal_variance = np.array(hyperparameters.signal_variance)
        self._weights = -0.5 / hyperparameters.length_scales**2          # W (n_out, d)
        self._weights_t = np.ascontiguousarray(self._weights.T)           # Wᵀ (d, n_out)
        self._log_signal = np.log(self.signal_variance)                   # (n_out,)

    @property
    def n_out(self) -> int:
        return self._weights.shape[0]

    @property
    def dim(self) -> int:
        return self._weights.shape[1]

    def workspace(self, rows: int) -> 'CrossWorkspace':
        """Buffers for :meth:`cross` with ``rows`` points, so that the 1 kHz path allocates
        nothing."""
        return CrossWorkspace(np.empty((rows, self.dim)), np.empty((rows, self.n_out)),
                              np.empty((self.n_out, rows)))

    def cross(self, points: np.ndarray, x: np.ndarray,
              work: Optional['CrossWorkspace'] = None) -> np.ndarray:
        """Covariances k_j(z_m, x) of one input x (d,) with points Z (m, d), shape (n_out, m).

        With ``work`` (from :meth:`workspace`) the result is its ``out`` buffer, overwritten by
        the next call.
        """
        if work is None:
            work = self.workspace(len(points))
        covariances(points, np.ascontiguousarray(x, dtype=float), self._weights_t,
                    self._log_signal, work)
        return work.out

    def weighted_sum(self, points: np.ndarray, x: np.ndarray, weights: np.ndarray,
                     out: np.ndarray, work: 'CrossWorkspace') -> bool:
        """out_j = Σ_m k_j(z_m, x) w_j,m (a GP mean kᵀα) for x (d,) contiguous, Z (m, d) and
        weights (n_out, m), in one compiled call; False, and nothing computed, if x is not
        finite. ``work`` as for :meth:`cross`: ``work.out`` then holds k(Z, x)."""
        return _weighted_sum(points, x, self._weights_t, self._log_signal, weights, work, out)

    def matrix(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Covariance matrices K_j(A, B) of every joint, shape (n_out, len(A), len(B))."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        weights, log_signal = self._weights, self._log_signal
        result = np.empty((self.n_out, len(a), len(b)))
        rows = max(1, _BLOCK_ELEMENTS // max(1, len(b) * self.dim))
        for start in range(0, len(a), rows):
            block = np.square(a[start:start + rows, None, :] - b[None, :, :])
            exponent = np.moveaxis(block @ weights.T + log_signal, -1, 0)
            result[:, start:start + rows, :] = np.exp(exponent)
        return result


class CrossWorkspace(NamedTuple):
    """Buffers of :func:`covariances` for m points: (Z - x)² (m, d), exponents (m, n_out) and
    the result (n_out, m)."""

    squares: np.ndarray
    exponents: np.ndarray
    out: np.ndarray


@numba.njit(cache=True)
def covariances(points: np.ndarray, x: np.ndarray, weights_t: np.ndarray,
                log_signal: np.ndarray, work: CrossWorkspace) -> None:
    """work.out[j, m] = exp(Σ_d W_j,d (z_m,d - x_d)² + log σ_f,j²) for Z (m, d), x (d,),
    Wᵀ (d, n_out) and log σ_f² (n_out,)."""
    squares, exponents, out = work
    if points.shape[0] == 0:
        return
    for m in range(points.shape[0]):
        for c in range(points.shape[1]):
            difference = points[m, c] - x[c]
            squares[m, c] = difference * difference
    np.dot(squares, weights_t, exponents)
    for j in range(out.shape[0]):
        for m in range(out.shape[1]):
            out[j, m] = np.exp(exponents[m, j] + log_signal[j])


@numba.njit(cache=True)
def _weighted_sum(points, x, weights_t, log_signal, weights, work, out):
    """:meth:`SquaredExponentialARD.weighted_sum`."""
    for value in x:
        if not np.isfinite(value):
            return False
    covariances(points, x, weights_t, log_signal, work)
    for j in range(out.shape[0]):
        total = 0.0
        for m in range(weights.shape[1]):
            total += work.out[j, m] * weights[j, m]
        out[j] = total
    return True
