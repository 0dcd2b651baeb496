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
every ``refactor_interval`` active-set changes (adds and removals). Variances are clipped to
[0, σ_f²]; s ≥ σ_n² > 0.

Cost: as NumPy calls an update took ~60 passes over fixed-size arrays, whose overhead cost more
than the arithmetic (p50 ~330 µs at M = 100), so the update is one function compiled by numba
(:func:`_absorb` and its parts, cached on disk), which allocates nothing. At the learner's size
it is then bound by memory traffic: P and C of n = 7 joints at M = 300 are 10 MB as full
matrices, beyond the L2 cache and, with the other processes running, not kept in L3 between
samples; products and rank-one changes in separate passes moved ~20-30 MB per update. Two
choices bring that to one read of P and one read and write of C (P is written too when the
active set changes), ~7.5 MB:

* Symmetric storage. Every change of P and C above is a sum of symmetric rank-one terms, so
  only their upper triangles are stored, packed by rows: A_ic (i <= c) at
  i m - i (i - 1) / 2 + (c - i), m = M + 1 slots. A product reads each stored entry once::

      (A k)_i += A_ii k_i + Σ_{c>i} A_ic k_c,      (A k)_c += A_ic k_i   (c > i)

* Deferred changes. The rank-one changes of an update (P: the add's border, the removal; C:
  the Kalman step, the removal's pair) and the zeroing of a freed slot's row and column are
  kept pending; the next update applies them to one joint's triangle at a time and forms
  that triangle's product right after, while it is in the L2 cache (:func:`_sweep`). The
  removal reads the columns it needs through its own pending changes. What reads P or C
  between updates (variance, :meth:`refactor`, :meth:`state`) applies them first, with the
  same functions, so that reading changes no later result by a bit.

The mean prediction, with its check of x, is one compiled call too
(:meth:`SquaredExponentialARD.weighted_sum`, on α and Z only); a prediction with the variance
takes its mean from it, so both give the same mean to the last bit.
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

    Arrays have one spare slot (m = M + 1): a new point enters before the least useful one
    leaves. Free slots hold zeros in α, P and C, so every operation runs on the full, fixed-size
    arrays: the cost of an update does not depend on how many points are active. Per joint the
    upper triangles of P and C, packed by rows, are stacked into one (2, m (m + 1) / 2) array;
    changes of them may be pending (:class:`_Pending`) until the next update or read.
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
        self._triangles = np.zeros((n, 2, slots * (slots + 1) // 2))   # [P; C] per joint, packed
        self._alpha = np.zeros((n, slots))
        self._pending = _Pending.allocate(n, slots)
        self._inducing_noise = np.zeros((n, slots))        # D, zero on free slots
        self._changes = 0                                   # since the last re-factorisation
        self._work = _Workspace.allocate(self.kernel.workspace(slots), n, slots)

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
        self._settle()
        # k(Z, x), left there by the mean's weighted sum
        return mean, self._variance(_quadratic(self._triangles, self._work.cross.out))

    def predict_batch(self, inputs: np.ndarray, return_variance: bool = False
                      ) -> Union[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
        """:meth:`predict` for N inputs (N, d): mean (N, n_out) [and variance (N, n_out)]."""
        inputs = check_batch(inputs, self.dim)
        mean = np.empty((len(inputs), self.n_out))
        variance = np.empty_like(mean)
        if return_variance:
            self._settle()
            covariance = _unpack(self._triangles[:, 1], self._slots)
        for start in range(0, len(inputs), _BATCH_ROWS):
            k = self.kernel.matrix(inputs[start:start + _BATCH_ROWS], self._inputs)
            rows = slice(start, start + k.shape[1])
            mean[rows] = np.einsum('nbm,nm->bn', k, self._alpha)
            if return_variance:
                variance[rows] = self._variance(np.einsum('nbm,nbm->bn', k @ covariance, k))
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
            x, np.ascontiguousarray(y, dtype=float), k, self._inputs, self._active,
            self._triangles, self._alpha, self._inducing_noise, self._size, self._signal,
            self._noise, int(config.capacity), float(config.novelty_threshold),
            float(config.forgetting_rate), float(config.jitter), float(config.min_pivot),
            self._pending, self._work)
        self._size += (added >= 0) - (removed >= 0)
        self._changes += (added >= 0) + (removed >= 0)
        if self._changes >= config.refactor_interval:
            self.refactor()
        action = (ABSORBED if removed == added else REPLACED) if removed >= 0 else (
            ADDED if added >= 0 else ABSORBED)
        return UpdateResult(True, action, '', self._work.residual.copy())

    def refactor(self) -> None:
        """Rebuild P = (K(Z, Z) + D)⁻¹ from a Cholesky factorisation.

        Predictions do not change (they use α and C only); later updates use the fresh P.
        """
        self._settle()
        self._changes = 0
        slots = np.flatnonzero(self._active)
        if slots.size == 0:
            return
        gram = self.kernel.matrix(self._inputs[slots], self._inputs[slots])
        gram += self._inducing_noise[:, slots, None] * np.eye(slots.size)
        try:
            inverse_factor = np.linalg.inv(np.linalg.cholesky(gram))
        except np.linalg.LinAlgError:   # unreachable for finite Z: λ_min ≥ jitter σ_f²
            return
        projection = np.zeros((self.n_out, self._slots, self._slots))
        projection[:, slots[:, None], slots[None, :]] = (
            np.swapaxes(inverse_factor, 1, 2) @ inverse_factor)
        self._triangles[:, 0] = _pack(projection)

    def _settle(self) -> None:
        """Apply the pending changes of P and C (no effect on any result, see the module)."""
        _settle(self._triangles, self._pending)

    # ------------------------------------------------------------------ state

    def state(self) -> Dict[str, np.ndarray]:
        """Everything that defines the model besides hyperparameters and config, as arrays (see
        :mod:`.storage`): ``stack`` is [P; C; αᵀ] per joint, (n_out, 2 m + 1, m) with P and C
        in full, as the model stored them before they were packed."""
        self._settle()
        triangles, slots = self._triangles, self._slots
        stack = np.concatenate([_unpack(triangles[:, 0], slots), _unpack(triangles[:, 1], slots),
                                self._alpha[:, None, :]], axis=1)
        return {'inputs': self._inputs.copy(), 'active': self._active.copy(), 'stack': stack,
                'inducing_noise': self._inducing_noise.copy(), 'changes': np.array(self._changes)}

    @classmethod
    def from_state(cls, hyperparameters: Hyperparameters, config: SparseConfig,
                   state: Dict[str, np.ndarray]) -> 'SparseOnlineGP':
        """Inverse of :meth:`state` (P and C from their upper triangles); ValueError if the
        arrays do not fit the configuration."""
        model = cls(hyperparameters, config)
        slots = model._slots
        stack = np.zeros((model.n_out, 2 * slots + 1, slots))
        for name, target in (('inputs', model._inputs), ('active', model._active),
                             ('stack', stack), ('inducing_noise', model._inducing_noise)):
            value = np.asarray(state[name])
            if value.shape != target.shape:
                raise ValueError(f'state {name!r} has shape {value.shape}, expected {target.shape}')
            target[...] = value
        model._triangles[:, 0] = _pack(stack[:, :slots])
        model._triangles[:, 1] = _pack(stack[:, slots:2 * slots])
        model._alpha[...] = stack[:, 2 * slots]
        model._changes = int(state['changes'])
        model._size = int(model._active.sum())
        if model._size > config.capacity:
            raise ValueError(f'state has {model._size} active points, capacity {config.capacity}')
        return model


def warm_up() -> None:
    """Compile the update's, the variance's and the kernel's loops now, or load them from
    numba's cache (~10 s to compile, ~0.2 s to load), so that no real sample waits for it: a
    tiny model takes a sample and makes a prediction with and without the variance."""
    model = SparseOnlineGP(Hyperparameters.default(2, 1))
    model.update(np.zeros(1), np.ones(2))
    model.predict(np.zeros(1), return_variance=True)


def _pack(full: np.ndarray) -> np.ndarray:
    """Upper triangles (n, m (m + 1) / 2), packed by rows, of matrices (n, m, m)."""
    rows, columns = np.triu_indices(full.shape[-1])
    return full[:, rows, columns]


def _unpack(triangles: np.ndarray, slots: int) -> np.ndarray:
    """The symmetric matrices (n, m, m) of upper triangles packed by rows (n, m (m + 1) / 2)."""
    rows, columns = np.triu_indices(slots)
    full = np.empty((len(triangles), slots, slots))
    full[:, rows, columns] = triangles
    full[:, columns, rows] = triangles
    return full


class _Pending(NamedTuple):
    """Changes of P and C not yet applied, for n joints and m slots: Σ_t l_t r_tᵀ per joint
    (``left`` and ``right`` rows 0-1 for P, 2-4 for C), then zero row and column ``freed``."""

    left: np.ndarray        # (5, n, m)
    right: np.ndarray       # (5, n, m)
    counts: np.ndarray      # terms of P, terms of C, freed slot (-1: none)

    @classmethod
    def allocate(cls, n: int, m: int) -> '_Pending':
        return cls(np.zeros((5, n, m)), np.zeros((5, n, m)), np.array([0, 0, -1]))


class _Workspace(NamedTuple):
    """Buffers of :func:`_absorb`, for n joints and m slots."""

    cross: CrossWorkspace
    products: np.ndarray    # [P k; C k] per joint (n, 2, m)
    gain: np.ndarray        # (n, m)
    column: np.ndarray      # (n, m)
    residual: np.ndarray    # y - μ(x) (n,)
    variance: np.ndarray    # σ²(x) (n,)
    unexplained: np.ndarray  # γ (n,)

    @classmethod
    def allocate(cls, cross: CrossWorkspace, n: int, m: int) -> '_Workspace':
        return cls(cross, np.empty((n, 2, m)), np.empty((n, m)), np.empty((n, m)), np.empty(n),
                   np.empty(n), np.empty(n))


#: Rows of the pending changes of P and of C in :class:`_Pending`.
_PROJECTION_ROWS, _COVARIANCE_ROWS = 0, 2


@numba.njit(cache=True)
def _absorb(x, y, k, inputs, active, triangles, alpha, inducing_noise, size, signal, noise,
            capacity, novelty_threshold, forgetting_rate, jitter, min_pivot, pending, work):
    """Absorb the sample (x, y), k = k(Z, x) (the module docstring's add, Kalman step with
    forgetting, and removal), leaving its changes of P and C pending; returns the slots
    (added, removed), -1 for none; the residual is work.residual."""
    n, m = inducing_noise.shape
    gain, residual = work.gain, work.residual
    variance, unexplained = work.variance, work.unexplained
    _sweep(triangles, pending, k, work.products)
    h, ck = work.products[:, 0], work.products[:, 1]
    novelty = 0.0
    for j in range(n):
        residual[j] = y[j] - _dot(k[j], alpha[j])
        variance[j] = min(max(signal[j] + _dot(k[j], ck[j]), 0.0), signal[j])      # σ²(x)
        unexplained[j] = max(signal[j] - _dot(k[j], h[j]), 0.0)                     # γ
        novelty = max(novelty, unexplained[j] / signal[j])
    added = -1
    if size == 0 or novelty > novelty_threshold:
        added = _add_point(x, k, h, unexplained, signal, jitter, min_pivot, inputs, active,
                           inducing_noise, pending)
        size += 1
    for j in range(n):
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
            alpha[j, i] += v * step
            pending.left[_COVARIANCE_ROWS, j, i] = v * shrink
            pending.right[_COVARIANCE_ROWS, j, i] = v
    pending.counts[1] = 1
    removed = -1
    if size > capacity:
        removed = _least_useful(triangles, alpha, active, signal, pending)
        _remove_point(removed, triangles, alpha, pending, work)
        _free_slot(removed, inputs, active, alpha, inducing_noise, pending)
    return added, removed


@numba.njit(cache=True)
def _dot(a, b):
    """aᵀb for 1-D a, b of any strides."""
    total = 0.0
    for i in range(a.shape[0]):
        total += a[i] * b[i]
    return total


@numba.njit(cache=True)
def _sweep(triangles, pending, k, products):
    """:func:`_settle`, and products[j] = [P_j k_j; C_j k_j] of the settled matrices: per
    triangle a pass that settles it, if anything is pending, then one that forms its product,
    from the cache (0.36 MB a triangle at M = 300). Always the same two functions, so that a
    product's bits do not depend on when the changes were settled."""
    n = triangles.shape[0]
    for j in range(n):
        for matrix in range(2):
            triangle = triangles[j, matrix]
            if pending.counts[matrix] > 0 or pending.counts[2] >= 0:
                _settle_matrix(triangle, pending, matrix, j)
            _product(triangle, k[j], products[j, matrix])
    _clear(pending)


@numba.njit(cache=True)
def _settle(triangles, pending):
    """Apply every pending change to P and C; none is pending after."""
    n = triangles.shape[0]
    for j in range(n):
        for matrix in range(2):
            if pending.counts[matrix] > 0 or pending.counts[2] >= 0:
                _settle_matrix(triangles[j, matrix], pending, matrix, j)
    _clear(pending)


@numba.njit(cache=True)
def _clear(pending):
    """No change pending."""
    pending.counts[0] = 0
    pending.counts[1] = 0
    pending.counts[2] = -1


@numba.njit(cache=True)
def _row_start(i, m):
    """Where row i (A_ic for c = i..m-1) of an m x m upper triangle packed by rows starts."""
    return i * m - i * (i - 1) // 2


@numba.njit(cache=True)
def _settle_matrix(triangle, pending, matrix, j):
    """Joint j's P (``matrix`` 0) or C (1), stored as ``triangle``, += its 0 to 3 pending terms
    Σ_t l_t r_tᵀ, row by row; then row and column of the freed slot are zeroed."""
    m = pending.left.shape[2]
    first = _PROJECTION_ROWS if matrix == 0 else _COVARIANCE_ROWS
    terms, freed = pending.counts[matrix], pending.counts[2]
    left, right = pending.left, pending.right
    if terms == 1:
        a, first_right = left[first, j], right[first, j]
        for i in range(m):
            start = _row_start(i, m)
            row, ai, late = triangle[start:start + m - i], a[i], first_right[i:]
            for c in range(row.shape[0]):
                row[c] += ai * late[c]
    elif terms == 2:
        a, first_right = left[first, j], right[first, j]
        b, second_right = left[first + 1, j], right[first + 1, j]
        for i in range(m):
            start = _row_start(i, m)
            row, ai, late = triangle[start:start + m - i], a[i], first_right[i:]
            bi, second = b[i], second_right[i:]
            for c in range(row.shape[0]):
                row[c] += ai * late[c] + bi * second[c]
    elif terms == 3:
        a, first_right = left[first, j], right[first, j]
        b, second_right = left[first + 1, j], right[first + 1, j]
        d, third_right = left[first + 2, j], right[first + 2, j]
        for i in range(m):
            start = _row_start(i, m)
            row, ai, late = triangle[start:start + m - i], a[i], first_right[i:]
            bi, second, di, third = b[i], second_right[i:], d[i], third_right[i:]
            for c in range(row.shape[0]):
                row[c] += ai * late[c] + bi * second[c] + di * third[c]
    if freed >= 0:
        for i in range(freed):
            triangle[_row_start(i, m) + freed - i] = 0.0
        start = _row_start(freed, m)
        triangle[start:start + m - freed] = 0.0


@numba.njit(cache=True, fastmath={'reassoc'})
def _product(triangle, k, out):
    """out = A k for the symmetric m x m A stored as ``triangle``, row by row (the module
    docstring's product). The sums may be reassociated: the compiler then keeps vector partial
    sums of a row's dot product, where one chain of additions would bound the pass by the
    addition's latency (~3x slower); their order depends on m only, so the result is
    deterministic. (Two rows at a time were faster from the cache but ~2x slower from
    memory: the hardware prefetcher follows one stream better than two.)"""
    m = k.shape[0]
    out[:] = 0.0
    for i in range(m):
        start = _row_start(i, m)
        row = triangle[start:start + m - i]          # A_ic for c = i..m-1
        ki, ahead, tail = k[i], k[i:], out[i:]
        total = row[0] * ki
        for c in range(1, row.shape[0]):
            total += row[c] * ahead[c]
            tail[c] += ki * row[c]
        out[i] += total


@numba.njit(cache=True)
def _quadratic(triangles, k):
    """kᵀ C_j k per joint (n,), C settled."""
    n, m = k.shape
    result, product = np.empty(n), np.empty(m)
    for j in range(n):
        _product(triangles[j, 1], k[j], product)
        result[j] = _dot(k[j], product)
    return result


@numba.njit(cache=True)
def _add_point(x, k, h, unexplained, signal, jitter, min_pivot, inputs, active, inducing_noise,
               pending):
    """Make x an inducing input in the first free slot: queue P's Schur-complement border
    (pending P term 0), keep α and C (their new entries are zero), and turn k and h into the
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
            pending.left[_PROJECTION_ROWS, j, i] = border / pivot
            pending.right[_PROJECTION_ROWS, j, i] = border
            h[j, i] -= border * share
        k[j, slot] = signal[j]
        inducing_noise[j, slot] = pivot - unexplained[j]
    inputs[slot] = x
    active[slot] = True
    pending.counts[0] = 1
    return slot


@numba.njit(cache=True)
def _pending_column(triangles, matrix, left, right, slot, out):
    """Column ``slot`` of every A_j (P for ``matrix`` 0, C for 1) plus its pending terms
    Σ_t l_t,j r_t,jᵀ (left, right (terms, n, m)); the terms' part is read as their row
    ``slot`` (contiguous; their sum is symmetric)."""
    n, m = out.shape
    start = _row_start(slot, m)
    for j in range(n):
        triangle = triangles[j, matrix]
        for i in range(slot):
            out[j, i] = triangle[_row_start(i, m) + slot - i]
        for i in range(slot, m):
            out[j, i] = triangle[start + i - slot]
        for t in range(left.shape[0]):
            weight = left[t, j, slot]
            for i in range(m):
                out[j, i] += weight * right[t, j, i]


@numba.njit(cache=True)
def _least_useful(triangles, alpha, active, signal, pending):
    """Active slot with the smallest score max_j |α_j,i| / (P_j,ii σ_f,j), P with its pending
    changes."""
    n, m = alpha.shape
    first, last = _PROJECTION_ROWS, _PROJECTION_ROWS + pending.counts[0]
    left, right = pending.left[first:last], pending.right[first:last]
    best, best_score = -1, np.inf
    for i in range(m):
        if not active[i]:
            continue
        start = _row_start(i, m)
        score = 0.0
        for j in range(n):
            diagonal = triangles[j, 0, start]
            for t in range(left.shape[0]):
                diagonal += left[t, j, i] * right[t, j, i]
            score = max(score, abs(alpha[j, i]) / (diagonal * np.sqrt(signal[j])))
        if score < best_score:
            best, best_score = i, score
    return best


@numba.njit(cache=True)
def _remove_point(slot, triangles, alpha, pending, work):
    """Marginalise u at ``slot`` out of q(u) exactly: update α, queue the changes of P (one
    term) and C (two terms); :func:`_free_slot` then clears the slot."""
    n, m = alpha.shape
    column = work.column
    terms_p, terms_c = pending.counts[0], pending.counts[1]
    row = _PROJECTION_ROWS + terms_p
    _pending_column(triangles, 0, pending.left[_PROJECTION_ROWS:row],
                    pending.right[_PROJECTION_ROWS:row], slot, column)
    a = work.gain                       # v is no longer needed: a = P e_i / P_ii
    for j in range(n):
        pivot = column[j, slot]
        alpha_slot = alpha[j, slot]
        for i in range(m):
            a[j, i] = column[j, i] / pivot
            alpha[j, i] -= alpha_slot * a[j, i]
            pending.left[row, j, i] = column[j, i] / -pivot
            pending.right[row, j, i] = column[j, i]
    first = _COVARIANCE_ROWS + terms_c
    _pending_column(triangles, 1, pending.left[_COVARIANCE_ROWS:first],
                    pending.right[_COVARIANCE_ROWS:first], slot, column)
    for j in range(n):
        half = 0.5 * column[j, slot]
        for i in range(m):
            b = column[j, i] - half * a[j, i]
            pending.left[first, j, i] = -a[j, i]
            pending.right[first, j, i] = b
            pending.left[first + 1, j, i] = -b
            pending.right[first + 1, j, i] = a[j, i]
    pending.counts[0] = terms_p + 1
    pending.counts[1] = terms_c + 2


@numba.njit(cache=True)
def _free_slot(slot, inputs, active, alpha, inducing_noise, pending):
    """Zero the slot's α, D and z, mark it free, and queue the zeroing of its rows and columns
    of P and C."""
    for j in range(alpha.shape[0]):
        alpha[j, slot] = 0.0
        inducing_noise[j, slot] = 0.0
    inputs[slot] = 0.0
    active[slot] = False
    pending.counts[2] = slot
