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

Cost: an update is a handful of passes over fixed-size arrays, but as NumPy calls it took ~60
of them, whose overhead cost more than the arithmetic (p50 ~330 µs at M = 100). The update is
therefore one function compiled by numba (:func:`_absorb` and its parts, cached on disk): the
rank-one changes of P (add, remove) and of C (Kalman step, remove) are collected and applied
at the end in one pass over each matrix; the removal reads the columns it needs through the
pending changes. The compiled part allocates nothing. The mean prediction, with its check of
x, is one compiled call too (:meth:`SquaredExponentialARD.weighted_sum`); a prediction with
the variance takes its mean from it, so both give the same mean to the last bit.
"""

from dataclasses import dataclass
from typing import Dict, NamedTuple, Tuple, Union

import numba
import numpy as np

from .expansion import KernelExpansion
from .hyperparameters import Hyperparameters
from .kernel import CrossWorkspace, SquaredExponentialARD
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
    and αᵀ are stacked into one (2 (M + 1) + 1, M + 1) array, so one matrix-vector product
    gives P k, C k and μ = αᵀk.
    """

    def __init__(self, hyperparameters: Hyperparameters, config: SparseConfig = SparseConfig()):
        self.config = config
        self.hyperparameters = hyperparameters
        self.kernel = SquaredExponentialARD(hyperparameters)
        self._signal = self.kernel.signal_variance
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
        self._work = _Workspace.allocate(self.kernel.workspace(slots), n, slots)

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
        if not return_variance:
            x = np.ascontiguousarray(x, dtype=float)
            mean = np.empty(self.n_out)
            if x.shape != (self.dim,) or not self.kernel.weighted_sum(
                    self._inputs, x, self._alpha, mean, self._work.cross):
                check_query(x, self.dim)    # raises, with the reason
            return mean
        mean = self.predict(x)
        k = self._work.cross.out          # k(Z, x), left there by the mean's weighted sum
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

    def expansions(self) -> Tuple[KernelExpansion]:
        """The mean as one kernel expansion over the active points, in slot order (copies)."""
        active = self._active
        return (KernelExpansion(self.hyperparameters.length_scales, self._signal,
                                self._inputs[active], self._alpha[:, active]),)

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
        return self._absorb(x, y)

    def _absorb(self, x: np.ndarray, y: np.ndarray) -> UpdateResult:
        """:meth:`update` for a sample already checked by the caller (see :func:`_absorb`)."""
        config = self.config
        x = np.ascontiguousarray(x, dtype=float)
        k = self.kernel.cross(self._inputs, x, work=self._work.cross)
        added, removed = _absorb(
            x, np.ascontiguousarray(y, dtype=float), k, self._inputs, self._active, self._stack,
            self._inducing_noise, self._size, self._signal, self._noise, int(config.capacity),
            float(config.novelty_threshold), float(config.forgetting_rate), float(config.jitter),
            float(config.min_pivot), self._work)
        self._size += (added >= 0) - (removed >= 0)
        self._changes += (added >= 0) + (removed >= 0)
        if self._changes >= config.refactor_interval:
            self.refactor()
        action = (ABSORBED if removed == added else REPLACED) if removed >= 0 else (
            ADDED if added >= 0 else ABSORBED)
        return UpdateResult(True, action, '', self._work.residual.copy())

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


def warm_up() -> None:
    """Compile the update's and the kernel's loops now, or load them from numba's cache
    (~10 s to compile, ~0.2 s to load), so that no real sample waits for it: a tiny model
    takes a sample and makes a prediction. Models of one output and of several use the same
    argument types but for α's layout (its (1, M) view is contiguous), so both are warmed up."""
    for n_out in (1, 2):
        model = SparseOnlineGP(Hyperparameters.default(n_out, 1))
        model.update(np.zeros(1), np.ones(n_out))
        model.predict(np.zeros(1))


class _Workspace(NamedTuple):
    """Buffers of :func:`_absorb`, for n joints and m slots; ``left`` and ``right`` hold the
    pending rank-one changes l rᵀ, of P in rows 0-1 and of C in rows 2-4."""

    cross: CrossWorkspace
    products: np.ndarray    # [P k; C k; μ] per joint (n, 2 m + 1)
    gain: np.ndarray        # (n, m)
    left: np.ndarray        # (5, n, m)
    right: np.ndarray       # (5, n, m)
    column: np.ndarray      # (n, m)
    residual: np.ndarray    # y - μ(x) (n,)
    variance: np.ndarray    # σ²(x) (n,)
    unexplained: np.ndarray  # γ (n,)

    @classmethod
    def allocate(cls, cross: CrossWorkspace, n: int, m: int) -> '_Workspace':
        return cls(cross, np.empty((n, 2 * m + 1)), np.empty((n, m)), np.zeros((5, n, m)),
                   np.zeros((5, n, m)), np.empty((n, m)), np.empty(n), np.empty(n), np.empty(n))


#: Rows of the pending changes in :class:`_Workspace`.
_PROJECTION_ROWS, _COVARIANCE_ROWS = 0, 2


@numba.njit(cache=True)
def _absorb(x, y, k, inputs, active, stack, inducing_noise, size, signal, noise, capacity,
            novelty_threshold, forgetting_rate, jitter, min_pivot, work):
    """Absorb the sample (x, y), k = k(Z, x) (the module docstring's add, Kalman step with
    forgetting, and removal); returns the slots (added, removed), -1 for none; the residual
    is work.residual."""
    n, m = inducing_noise.shape
    products, gain, residual = work.products, work.gain, work.residual
    variance, unexplained = work.variance, work.unexplained
    for j in range(n):
        np.dot(stack[j], k[j], products[j])
    h, ck = products[:, :m], products[:, m:2 * m]
    novelty = 0.0
    for j in range(n):
        residual[j] = y[j] - products[j, 2 * m]
        variance[j] = min(max(signal[j] + _dot(k[j], ck[j]), 0.0), signal[j])      # σ²(x)
        unexplained[j] = max(signal[j] - _dot(k[j], h[j]), 0.0)                     # γ
        novelty = max(novelty, unexplained[j] / signal[j])
    pending_p, pending_c = 0, 0
    added = -1
    if size == 0 or novelty > novelty_threshold:
        added = _add_point(x, k, h, unexplained, signal, jitter, min_pivot, inputs, active,
                           inducing_noise, work)
        pending_p += 1
        size += 1
    for j in range(n):
        alpha = stack[j, 2 * m]
        for i in range(m):
            gain[j, i] = ck[j, i] + h[j, i]                                          # v = P S P k
        along = max(_dot(k[j], gain[j]), _TINY * signal[j])                         # q = hᵀ S h
        prior = _dot(k[j], h[j])                                                    # hᵀ (K + D) h
        inflation = min(forgetting_rate, max(prior - along, 0.0) / along)            # δ
        innovation = noise[j] + variance[j] + inflation * along                       # s
        scale = 1.0 + inflation
        step = residual[j] / innovation
        shrink = inflation / (along * scale * scale) - 1.0 / innovation
        for i in range(m):
            v = gain[j, i] * scale                                                    # (1 + δ) v
            alpha[i] += v * step
            work.left[_COVARIANCE_ROWS, j, i] = v * shrink
            work.right[_COVARIANCE_ROWS, j, i] = v
    pending_c += 1
    removed = -1
    if size > capacity:
        removed = _least_useful(stack, active, signal, work, pending_p)
        _remove_point(removed, stack, work, pending_p, pending_c)
        pending_p += 1
        pending_c += 2
    _apply(stack, 0, work.left[:pending_p], work.right[:pending_p])
    _apply(stack, m, work.left[_COVARIANCE_ROWS:_COVARIANCE_ROWS + pending_c],
           work.right[_COVARIANCE_ROWS:_COVARIANCE_ROWS + pending_c])
    if removed >= 0:
        _free_slot(removed, inputs, active, stack, inducing_noise)
    return added, removed


@numba.njit(cache=True)
def _dot(a, b):
    """aᵀb for 1-D a, b of any strides."""
    total = 0.0
    for i in range(a.shape[0]):
        total += a[i] * b[i]
    return total


@numba.njit(cache=True)
def _add_point(x, k, h, unexplained, signal, jitter, min_pivot, inputs, active, inducing_noise,
               work):
    """Make x an inducing input in the first free slot: queue P's Schur-complement border
    (pending row 0), keep α and C (their new entries are zero), and turn k and h into the
    covariances with and the projection on the grown set. Returns the slot."""
    n, m = k.shape
    slot = 0
    while active[slot]:
        slot += 1
    for j in range(n):
        pivot = max(unexplained[j], min_pivot * signal[j]) + jitter * signal[j]
        share = unexplained[j] / pivot
        for i in range(m):
            border = -1.0 if i == slot else h[j, i]
            work.left[_PROJECTION_ROWS, j, i] = border / pivot
            work.right[_PROJECTION_ROWS, j, i] = border
            h[j, i] -= border * share
        k[j, slot] = signal[j]
        inducing_noise[j, slot] = pivot - unexplained[j]
    inputs[slot] = x
    active[slot] = True
    return slot


@numba.njit(cache=True)
def _pending_column(stack, offset, left, right, slot, out):
    """Column ``slot`` of every A_j = stack[j, offset:offset + m] + Σ_t l_t,j r_t,jᵀ, read as
    row ``slot`` (contiguous; A_j and every pending l rᵀ are symmetric)."""
    n, m = out.shape
    for j in range(n):
        for i in range(m):
            out[j, i] = stack[j, offset + slot, i]
        for t in range(left.shape[0]):
            weight = left[t, j, slot]
            for i in range(m):
                out[j, i] += weight * right[t, j, i]


@numba.njit(cache=True)
def _least_useful(stack, active, signal, work, pending_p):
    """Active slot with the smallest score max_j |α_j,i| / (P_j,ii σ_f,j), P with its pending
    changes."""
    n, m = work.gain.shape
    left, right = work.left[:pending_p], work.right[:pending_p]
    best, best_score = -1, np.inf
    for i in range(m):
        if not active[i]:
            continue
        score = 0.0
        for j in range(n):
            diagonal = stack[j, i, i]
            for t in range(pending_p):
                diagonal += left[t, j, i] * right[t, j, i]
            score = max(score, abs(stack[j, 2 * m, i]) / (diagonal * np.sqrt(signal[j])))
        if score < best_score:
            best, best_score = i, score
    return best


@numba.njit(cache=True)
def _remove_point(slot, stack, work, pending_p, pending_c):
    """Marginalise u at ``slot`` out of q(u) exactly: update α, queue the changes of P (one
    row) and C (two rows); :func:`_free_slot` then clears the slot."""
    n, m = work.gain.shape
    column = work.column
    _pending_column(stack, 0, work.left[:pending_p], work.right[:pending_p], slot, column)
    a = work.gain                       # v is no longer needed: a = P e_i / P_ii
    row = pending_p
    for j in range(n):
        pivot = column[j, slot]
        alpha_slot = stack[j, 2 * m, slot]
        for i in range(m):
            a[j, i] = column[j, i] / pivot
            stack[j, 2 * m, i] -= alpha_slot * a[j, i]
            work.left[row, j, i] = column[j, i] / -pivot
            work.right[row, j, i] = column[j, i]
    first = _COVARIANCE_ROWS + pending_c
    _pending_column(stack, m, work.left[_COVARIANCE_ROWS:first],
                    work.right[_COVARIANCE_ROWS:first], slot, column)
    for j in range(n):
        half = 0.5 * column[j, slot]
        for i in range(m):
            b = column[j, i] - half * a[j, i]
            work.left[first, j, i] = -a[j, i]
            work.right[first, j, i] = b
            work.left[first + 1, j, i] = -b
            work.right[first + 1, j, i] = a[j, i]


@numba.njit(cache=True)
def _apply(stack, offset, left, right):
    """stack[j, offset:offset + m] += Σ_t l_t,j r_t,jᵀ for 0 to 3 terms t, in one pass over each
    row."""
    terms, n, m = left.shape
    if terms == 0:
        return
    for j in range(n):
        first, second, third = right[0, j], right[min(1, terms - 1), j], right[terms - 1, j]
        for i in range(m):
            target = stack[j, offset + i]
            a = left[0, j, i]
            if terms == 1:
                for c in range(m):
                    target[c] += a * first[c]
            elif terms == 2:
                b = left[1, j, i]
                for c in range(m):
                    target[c] += a * first[c] + b * second[c]
            else:
                b, d = left[1, j, i], left[2, j, i]
                for c in range(m):
                    target[c] += a * first[c] + b * second[c] + d * third[c]


@numba.njit(cache=True)
def _free_slot(slot, inputs, active, stack, inducing_noise):
    """Zero the slot's rows and columns of P and C, its α, D and z, and mark it free."""
    n, m = inducing_noise.shape
    for j in range(n):
        stack[j, slot, :] = 0.0
        stack[j, m + slot, :] = 0.0
        stack[j, :2 * m, slot] = 0.0
        stack[j, 2 * m, slot] = 0.0
        inducing_noise[j, slot] = 0.0
    inputs[slot] = 0.0
    active[slot] = False
