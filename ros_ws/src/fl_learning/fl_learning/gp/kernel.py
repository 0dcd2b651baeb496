"""Squared-exponential kernel with automatic relevance determination (ARD), one per joint.

For joint j (paper §4.1: "a squared exponential kernel is employed")::

    k_j(x, x') = σ_f,j² exp(-½ Σ_d (x_d - x'_d)² / ℓ_j,d²)

All joints share the inputs, so one evaluation against a set of points Z returns every joint's
covariances at once: ``exp(W (Z - x)²ᵀ + log σ_f²)`` with W = -1 / (2 ℓ²) of shape (n_out, d),
one small matrix product for all joints. Distances are formed as differences (not by expanding
the square), so a point's covariance with itself is exactly σ_f².
"""

from typing import Optional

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
        self._log_signal = np.log(self.signal_variance)[:, None]          # (n_out, 1)

    @property
    def n_out(self) -> int:
        return self._weights.shape[0]

    @property
    def dim(self) -> int:
        return self._weights.shape[1]

    def workspace(self, rows: int) -> np.ndarray:
        """A buffer for :meth:`cross` with ``rows`` points (contiguous: the element-wise steps
        on it measured 2-4x faster than on a strided view)."""
        return np.empty((rows, self.dim))

    def cross(self, points: np.ndarray, x: np.ndarray, out: Optional[np.ndarray] = None,
              work: Optional[np.ndarray] = None) -> np.ndarray:
        """Covariances k_j(z_m, x) of one input x (d,) with points Z (m, d), shape (n_out, m).

        ``out`` (n_out, m) and ``work`` (from :meth:`workspace`) are optional preallocated
        buffers; the 1 kHz path passes them to avoid allocation.
        """
        if work is None:
            work = self.workspace(len(points))
        np.subtract(points, x, out=work)
        np.square(work, out=work)
        out = np.matmul(self._weights, work.T, out=out)
        out += self._log_signal
        return np.exp(out, out=out)

    def matrix(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Covariance matrices K_j(A, B) of every joint, shape (n_out, len(A), len(B))."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        weights, log_signal = self._weights, self._log_signal[:, 0]
        result = np.empty((self.n_out, len(a), len(b)))
        rows = max(1, _BLOCK_ELEMENTS // max(1, len(b) * self.dim))
        for start in range(0, len(a), rows):
            block = np.square(a[start:start + rows, None, :] - b[None, :, :])
            exponent = np.moveaxis(block @ weights.T + log_signal, -1, 0)
            result[:, start:start + rows, :] = np.exp(exponent)
        return result
