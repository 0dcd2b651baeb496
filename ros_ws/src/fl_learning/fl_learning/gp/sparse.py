"""Sparse online GP with a bounded active set shared by all joints (Csató–Opper style).

Model, per joint j (conditionally independent GPs, paper eq. 22). The posterior over the inducing
values u_j at M inducing inputs Z (shared by the joints, since every joint sees the same input
x) is a Gaussian q(u_j) = N(m_j, S_j); the function elsewhere follows the prior conditional
p(f | u). With P_j = (K_j(Z, Z) + D_j)⁻¹ it is kept in the Csató–Opper parametrisation
[Csató & Opper, Sparse on-line Gaussian processes, Neural Computation 14(3), 2002]::

    α_j = P_j m_j,        C_j = P_j S_j P_j - P_j

so that for a query x with k = k_j(Z, x)::

    μ_j(x) = kᵀ α_j                      (mean, O(M))
    σ_j²(x) = k_j(x, x) + kᵀ C_j k       (variance of f_j(x), O(M²), only on request)

Inducing values are slightly noisy function values, u_i = f(z_i) + N(0, D_i) — still an exact
Gaussian model — with D_i = ``jitter`` σ_f² + max(0, ``min_pivot`` σ_f² - γ_i), γ_i the prior
variance of f(z_i) unexplained by the points before it. The jitter bounds λ_min(K + D) ≥ jitter
σ_f², so cond(K + D) ≤ 1 + M / jitter for any data (pivots alone cannot: for smooth kernels the
smallest eigenvalue can be far below every pivot). The pivot floor bounds the Schur pivots of
P's rank-one borders, whose round-off otherwise grows without bound on nearly dependent points;
with a shared Z this matters, since an input novel for one joint can be redundant for another
(γ_j ≈ 0), and it only adds noise to an inducing value that carries almost no new information
for that joint. Defaults 1e-6 (GPflow's default jitter too) and 1e-3 kept P accurate to 1e-8
over 1e5 updates and to 1e-5 on 600 nearly dependent points (tests). As both go to 0, the model
with every sample an inducing point is the exact GP (the tests use 1e-12 on well-separated
points).

Absorbing a sample (x, y), all joints at once, O(M²): with h = P k (projection on Z) and
γ = k(x, x) - kᵀ h (prior variance of f(x) left unexplained by u), y | u ~ N(hᵀu, σ_n² + γ)
exactly for one sample; treating samples as conditionally independent given u (the FITC
assumption) the update is a Kalman step::

    s = σ_n² + σ²(x),  r = y - μ(x),  v = C k + h
    α ← α + v r / s,   C ← C - v vᵀ / s

Growing the active set: x becomes an inducing input when its novelty max_j γ_j / σ_f,j²
(approximate linear dependence) exceeds ``novelty_threshold``. Adding it is exact: the new
inducing value given u has mean hᵀm and variance γ + D, which leaves α and C unchanged apart
from a zero entry (Csató–Opper); P grows by a Schur-complement border with pivot p = γ + D.
The sample is then absorbed with the projection on the grown set, h ← h - (h - e_x) γ / p
(≈ e_x for the joints x is novel for, ≈ h for those it is redundant for).

Full active set (``capacity`` M points): the point is added, the sample absorbed, then the point
with the smallest score ε_i = max_j |α_j,i| / (P_j,ii σ_f,j) is removed. ε_i is the change of the
posterior mean at z_i when u_i is marginalised out (Csató–Opper's score; the leave-one-out
residual of a kernel interpolant), relative to the joint's signal scale. Removal is exact
marginalisation of q(u_i), with a = P e_i / P_ii, b = C e_i - ½ C_ii a::

    α ← α - α_i a,   P ← P - P e_i e_iᵀ P / P_ii,   C ← C - a bᵀ - b aᵀ

If the new point itself scores lowest, add-absorb-remove equals absorbing by projection and the
update reports ``absorbed``.

Forgetting (adaptation to changed dynamics, e.g. a payload) is directional: before a sample is
absorbed, the information along its own direction is reduced, S ← S + δ S h hᵀ S / (hᵀ S h),
i.e. the variance of hᵀu grows by the factor 1 + δ (``forgetting_rate``), capped at its prior
value hᵀ (K + D) h; in this parametrisation C ← C + δ v vᵀ / q with v = C k + h and q = kᵀv =
hᵀ S h, merged with the Kalman step into one rank-one update. Only directions that new data
excites forget, so the model keeps what it learnt in regions it does not visit (uniform
exponential forgetting, S ← S + ε (K - S), measurably destroyed the accuracy of a small active
set on a trajectory), and the gain along an excited direction settles at about δ: old
information there decays by 1 / (1 + δ) per sample, a time constant of 1/δ samples of local data.
S stays between 0 and the prior: bounded, no wind-up.

Numerics, all at deterministic moments: P is rebuilt from a Cholesky factorisation of K + D
every ``refactor_interval`` active-set changes (adds and removals), which also symmetrises C.
Variances are clipped to [0, σ_f²]; s ≥ σ_n² > 0.
"""

from dataclasses import dataclass
from typing import Dict, Tuple, Union

import numpy as np
from scipy.linalg import blas

from .hyperparameters import Hyperparameters
from .kernel import SquaredExponentialARD
from .samples import (ABSORBED, ADDED, REPLACED, UpdateResult, check_batch, check_query, rejected,
                      sample_problem)

#: Floor of hᵀ S h relative to σ_f² in the forgetting step (no 0 / 0; less inflation below it).
_TINY = 1e-12
#: Lowest allowed ``jitter``: cond(K + D), up to 1 + M / jitter, must leave digits in P's
#: rank-one updates.
_MIN_JITTER = 1e-12
#: Query rows per block in :meth:`SparseOnlineGP.predict_batch`.
_BATCH_ROWS = 256


@dataclass(frozen=True)
class SparseConfig:
    """Configuration of :class:`SparseOnlineGP`.

    :param capacity: M, the most inducing points kept (default from ``bench gp``, accuracy vs M).
    :param novelty_threshold: add x when max_j γ_j(x) / σ_f,j² exceeds this, in [0, 1).
    :param forgetting_rate: δ in [0, 1), the directional forgetting per sample (time constant
        1/δ samples of local data); 0 keeps all information.
    :param jitter: the least variance of the inducing values' noise, relative to σ_f²; bounds
        cond(K + D) by 1 + M / jitter.
    :param min_pivot: the least Schur pivot when adding a point, relative to σ_f².
    :param refactor_interval: active-set changes between rebuilds of P from scratch (>= 1).
    """

    capacity: int = 100
    novelty_threshold: float = 1e-2
    forgetting_rate: float = 3e-3
    jitter: float = 1e-6
    min_pivot: float = 1e-3
    refactor_interval: int = 500

    def __post_init__(self) -> None:
        if self.capacity < 1:
            raise ValueError(f'capacity must be >= 1, got {self.capacity}')
        if not 0.0 <= self.novelty_threshold < 1.0:
            raise ValueError(f'novelty_threshold must be in [0, 1), got {self.novelty_threshold}')
        if not 0.0 <= self.forgetting_rate < 1.0:
            raise ValueError(f'forgetting_rate must be in [0, 1), got {self.forgetting_rate}')
        if not _MIN_JITTER <= self.jitter < 1.0:
            raise ValueError(f'jitter must be in [{_MIN_JITTER}, 1), got {self.jitter}')
        if not 0.0 <= self.min_pivot < 1.0:
            raise ValueError(f'min_pivot must be in [0, 1), got {self.min_pivot}')
        if self.refactor_interval < 1:
            raise ValueError(f'refactor_interval must be >= 1, got {self.refactor_interval}')


class SparseOnlineGP:
    """Bounded-cost online GP for n_out outputs on R^d inputs (see the module docstring).

    Arrays have one spare slot (M + 1): a new point enters before the least useful one leaves.
    Free slots hold zeros in α, P and C, so every operation runs on the full, fixed-size arrays:
    the cost of an update does not depend on how many points are active. Per joint, P, C
    and αᵀ are stacked into one (2 (M + 1) + 1, M + 1) array, so one batched matrix-vector
    product gives P k, C k and μ = αᵀk for all joints.
    """

    def __init__(self, hyperparameters: Hyperparameters, config: SparseConfig = SparseConfig()):
        self.config = config
        self.hyperparameters = hyperparameters
        self.kernel = SquaredExponentialARD(hyperparameters)
        self._signal = self.kernel.signal_variance
        self._inverse_signal = 1.0 / self._signal
        self._signal_std = np.sqrt(self._signal)
        self._noise = np.array(hyperparameters.noise_variance)
        n, d, slots = self.n_out, self.dim, config.capacity + 1
        self._slots = slots
        self._inputs = np.zeros((slots, d))                 # Z, free rows zero
        self._active = np.zeros(slots, dtype=bool)
        self._size = 0
        self._stack = np.zeros((n, 2 * slots + 1, slots))  # [P; C; αᵀ] per joint
        self._stack_views()
        self._inducing_noise = np.zeros((n, slots))        # D, zero on free slots
        self._changes = 0                                   # since the last re-factorisation
        self._work = self.kernel.workspace(slots)
        self._k = np.empty((n, slots))
        self._products = np.empty((n, 2 * slots + 1, 1))

    def _stack_views(self) -> None:
        slots = self._slots
        self._projection = self._stack[:, :slots]          # P = (K + D)⁻¹
        self._covariance = self._stack[:, slots:2 * slots]
        self._alpha = self._stack[:, 2 * slots]

    def __getstate__(self) -> dict:
        """Pickled without the views into the stack: unpickled views must alias it again, with
        the same strides, so that a model fitted in a worker process updates bit for bit as one
        fitted here (a compacted copy would round differently)."""
        return {k: v for k, v in self.__dict__.items()
                if k not in ('_projection', '_covariance', '_alpha')}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._stack_views()

    @property
    def n_out(self) -> int:
        return self.hyperparameters.n_out

    @property
    def dim(self) -> int:
        return self.hyperparameters.dim

    @property
    def size(self) -> int:
        """Number of active (inducing) points."""
        return self._size

    @property
    def capacity(self) -> int:
        """M, the most active points kept between updates."""
        return self.config.capacity

    @property
    def inducing_inputs(self) -> np.ndarray:
        """Z, the active points (size, d), in slot order (a copy)."""
        return self._inputs[self._active]

    # ------------------------------------------------------------------ prediction

    def predict(self, x: np.ndarray, return_variance: bool = False
                ) -> Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
        """Posterior mean μ(x) (n_out,) and, on request, the variance of f(x) (n_out,).

        The variance is that of the latent function; add ``noise_variance`` for a new
        observation's.
        """
        x = check_query(x, self.dim)
        k = self.kernel.cross(self._inputs, x, out=self._k, work=self._work)
        mean = np.vecdot(k, self._alpha)
        if not return_variance:
            return mean
        ck = np.matmul(self._covariance, k[:, :, None])[:, :, 0]
        return mean, self._variance(np.vecdot(k, ck))

    def predict_batch(self, inputs: np.ndarray, return_variance: bool = False
                      ) -> Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
        """:meth:`predict` for N inputs (N, d): mean (N, n_out) [and variance (N, n_out)]."""
        inputs = check_batch(inputs, self.dim)
        mean = np.empty((len(inputs), self.n_out))
        variance = np.empty_like(mean)
        for start in range(0, len(inputs), _BATCH_ROWS):
            k = self.kernel.matrix(inputs[start:start + _BATCH_ROWS], self._inputs)
            rows = slice(start, start + k.shape[1])
            mean[rows] = np.einsum('nbm,nm->bn', k, self._alpha)
            if return_variance:
                variance[rows] = self._variance(np.einsum('nbm,nbm->bn', k @ self._covariance, k))
        return (mean, variance) if return_variance else mean

    def _variance(self, quadratic: np.ndarray) -> np.ndarray:
        """σ²(x) = σ_f² + kᵀ C k, clipped to [0, σ_f²]."""
        return np.minimum(np.maximum(self._signal + quadratic, 0.0), self._signal)

    # ------------------------------------------------------------------ learning

    def update(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        """Learn one sample: x (d,) input, y (n_out,) observed outputs.

        Returns what happened; an invalid sample (wrong shape, not finite) is rejected with
        the reason and changes nothing.
        """
        problem = sample_problem(x, y, self.dim, self.n_out)
        if problem:
            return rejected(problem)
        return self._absorb(np.asarray(x, dtype=float), np.asarray(y, dtype=float))

    def _absorb(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        """:meth:`update` for a sample already checked by the caller.

        The rank-one changes of P (add, remove) and of C (Kalman step, remove) are collected
        and applied at the end in one pass over each matrix (:class:`_LowRankUpdate`); the
        removal reads the columns it needs through the pending changes.
        """
        config, slots = self.config, self._slots
        k = self.kernel.cross(self._inputs, x, out=self._k, work=self._work)
        products = np.matmul(self._stack, k[:, :, None], out=self._products)[:, :, 0]
        h = products[:, :slots]
        ck = products[:, slots:2 * slots]
        residual = y - products[:, -1]
        variance = self._variance(np.vecdot(k, ck))                        # σ²(x)
        unexplained = np.maximum(self._signal - np.vecdot(k, h), 0.0)     # γ
        projection = _LowRankUpdate(self._projection)
        covariance = _LowRankUpdate(self._covariance)
        action, added = ABSORBED, -1
        if self._size == 0 or (unexplained * self._inverse_signal).max() > config.novelty_threshold:
            added = self._add_point(x, k, h, unexplained, projection)
            action = ADDED
        gain = ck + h                                                      # v = P S P k
        along = np.maximum(np.vecdot(k, gain), _TINY * self._signal)      # q = hᵀ S h
        prior = np.vecdot(k, h)                                            # hᵀ (K + D) h
        inflation = np.minimum(config.forgetting_rate,
                               np.maximum(prior - along, 0.0) / along)     # δ
        innovation = self._noise + variance + inflation * along           # s
        gain *= (1.0 + inflation)[:, None]                                 # v' = (1 + δ) v
        self._alpha += gain * (residual / innovation)[:, None]
        covariance.add(gain * (inflation / (along * (1.0 + inflation)**2)
                               - 1.0 / innovation)[:, None], gain)
        removed = -1
        if self._size > config.capacity:
            removed = self._least_useful(projection.diagonal())
            self._remove_point(removed, projection, covariance)
            action = ABSORBED if removed == added else REPLACED
        projection.apply()
        covariance.apply()
        if removed >= 0:
            self._free_slot(removed)
        if self._changes >= config.refactor_interval:
            self.refactor()
        return UpdateResult(True, action, '', residual)

    def _add_point(self, x: np.ndarray, k: np.ndarray, h: np.ndarray, unexplained: np.ndarray,
                   projection: '_LowRankUpdate') -> int:
        """Make x an inducing input in the first free slot: border P (Schur complement, queued
        on ``projection``), keep α and C (their new entries are zero), and turn k and h into the
        covariances with and the projection on the grown set."""
        slot = int(np.argmin(self._active))
        pivot = (np.maximum(unexplained, self.config.min_pivot * self._signal)
                 + self.config.jitter * self._signal)
        border = h.copy()
        border[:, slot] = -1.0
        projection.add(border / pivot[:, None], border)
        h -= border * (unexplained / pivot)[:, None]
        k[:, slot] = self._signal
        self._inputs[slot] = x
        self._active[slot] = True
        self._inducing_noise[:, slot] = pivot - unexplained
        self._size += 1
        self._changes += 1
        return slot

    def _least_useful(self, projection_diagonal: np.ndarray) -> int:
        """Active slot with the smallest score max_j |α_j,i| / (P_j,ii σ_f,j)."""
        slots = np.flatnonzero(self._active)
        scores = np.max(np.abs(self._alpha[:, slots])
                        / (projection_diagonal[:, slots] * self._signal_std[:, None]), axis=0)
        return int(slots[np.argmin(scores)])

    def _remove_point(self, slot: int, projection: '_LowRankUpdate',
                      covariance: '_LowRankUpdate') -> None:
        """Marginalise u at ``slot`` out of q(u) exactly: update α, queue the changes of P and C
        (:meth:`_free_slot` then clears the slot)."""
        column = projection.column(slot)
        a = column / column[:, slot:slot + 1]
        self._alpha -= self._alpha[:, slot:slot + 1] * a
        projection.add(column / -column[:, slot:slot + 1], column)
        c_column = covariance.column(slot)
        b = c_column - 0.5 * c_column[:, slot:slot + 1] * a
        covariance.add(-a, b)
        covariance.add(-b, a)

    def _free_slot(self, slot: int) -> None:
        for array in (self._projection, self._covariance):
            array[:, slot, :] = 0.0
            array[:, :, slot] = 0.0
        self._alpha[:, slot] = 0.0
        self._inducing_noise[:, slot] = 0.0
        self._inputs[slot] = 0.0
        self._active[slot] = False
        self._size -= 1
        self._changes += 1

    def refactor(self) -> None:
        """Rebuild P = (K(Z, Z) + D)⁻¹ from a Cholesky factorisation and symmetrise C.

        Predictions do not change (they use α and C only); later updates use the fresh P.
        """
        self._changes = 0
        covariance = self._covariance
        covariance[...] = 0.5 * (covariance + np.swapaxes(covariance, 1, 2))
        slots = np.flatnonzero(self._active)
        if slots.size == 0:
            return
        gram = self.kernel.matrix(self._inputs[slots], self._inputs[slots])
        gram += self._inducing_noise[:, slots, None] * np.eye(slots.size)
        try:
            inverse_factor = np.linalg.inv(np.linalg.cholesky(gram))
        except np.linalg.LinAlgError:   # unreachable for finite Z: λ_min ≥ jitter σ_f²
            return
        self._projection[:, slots[:, None], slots[None, :]] = (
            np.swapaxes(inverse_factor, 1, 2) @ inverse_factor)

    # ------------------------------------------------------------------ state

    def state(self) -> Dict[str, np.ndarray]:
        """Everything that defines the model besides hyperparameters and config, as array
        copies (see :mod:`.storage`)."""
        return {'inputs': self._inputs.copy(), 'active': self._active.copy(),
                'stack': self._stack.copy(), 'inducing_noise': self._inducing_noise.copy(),
                'changes': np.array(self._changes)}

    @classmethod
    def from_state(cls, hyperparameters: Hyperparameters, config: SparseConfig,
                   state: Dict[str, np.ndarray]) -> 'SparseOnlineGP':
        """Inverse of :meth:`state`; ValueError if the arrays do not fit the configuration."""
        model = cls(hyperparameters, config)
        for name, target in (('inputs', model._inputs), ('active', model._active),
                             ('stack', model._stack),
                             ('inducing_noise', model._inducing_noise)):
            value = np.asarray(state[name])
            if value.shape != target.shape:
                raise ValueError(f'state {name!r} has shape {value.shape}, expected {target.shape}')
            target[...] = value
        model._changes = int(state['changes'])
        model._size = int(model._active.sum())
        if model._size > config.capacity:
            raise ValueError(f'state has {model._size} active points, capacity {config.capacity}')
        return model


class _LowRankUpdate:
    """Pending A_j ← A_j + Σ_t l_t,j r_t,jᵀ for the stacked matrices A (n, m, m), applied in
    one pass per joint: A_jᵀ += R_jᵀ L_j, one BLAS dgemm of rank t on the (Fortran-ordered)
    transpose, in place. A rank-3 update in one pass measured 2.2x faster than three dger
    calls at m = 101 (the whole replacing update, 5-10 % faster); NumPy has no in-place
    batched low-rank update.
    """

    def __init__(self, matrices: np.ndarray):
        self.matrices = matrices
        self.left: list = []
        self.right: list = []

    def add(self, left: np.ndarray, right: np.ndarray) -> None:
        """Queue l rᵀ per joint, l and r of shape (n, m)."""
        self.left.append(left)
        self.right.append(right)

    def column(self, i: int) -> np.ndarray:
        """Column i of every updated A_j, (n, m), as if the queue were applied."""
        result = self.matrices[:, :, i].copy()
        for left, right in zip(self.left, self.right):
            result += left * right[:, i:i + 1]
        return result

    def diagonal(self) -> np.ndarray:
        """Diagonal of every updated A_j, (n, m), as if the queue were applied."""
        result = np.diagonal(self.matrices, axis1=1, axis2=2).copy()
        for left, right in zip(self.left, self.right):
            result += left * right
        return result

    def apply(self) -> None:
        if not self.left:
            return
        left, right = np.stack(self.left, axis=1), np.stack(self.right, axis=1)   # (n, t, m)
        for j in range(self.matrices.shape[0]):
            blas.dgemm(1.0, right[j].T, left[j].T, beta=1.0, c=self.matrices[j].T, trans_b=1,
                       overwrite_c=1)
