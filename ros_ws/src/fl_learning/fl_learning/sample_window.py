r"""Learning samples over a window of N consecutive transitions (eq. 12 on the window's mean).

One transition x_i → x_{i+1} under the command (q̈_d,i, f_i) gives the paper's sample (eq. 12)::

    q̈_g,i = (q̇_{i+1} − q̇_i) / T                       (fl_learning.gramian, the step's mean q̈)
    Y_i   = M̂(q_i)(q̈_d,i − q̈_g,i) + f_i                 [N m]

With the true mean acceleration q̈_i, Y_i = f*_i + M̂(q_i)(q̈_i − q̈_g,i), where f*_i is the mismatch
torque over the step: exact without noise.

Stale commands (realtime). The drive may apply over step i a command j < i, computed at x_j:
τ_j = M̂(q_j) q̈_d,j + η̂(q_j, q̇_j) + f_j. The arm obeys τ_j = M(q_i) q̈ + η(x_i) + τ_f at x_i,
so the mismatch at x_i is f*_i = τ_j − M̂(q_i) q̈_i − η̂(x_i), and the sample takes

    Y_i = τ_j − τ̂(q_i, q̇_i, q̈_g,i)        (τ̂ the nominal inverse dynamics, one RNEA pass)

which is eq. 12 when j = i (τ_i − M̂ q̈_g − η̂ = M̂(q̈_d − q̈_g) + f). Eq. 12 with the stale q̈_d,j
and f_j instead would carry M̂(q_i) q̈_d,j + η̂(x_i) − τ_j: up to 0.44 N m on the iiwa's joint 2
for a 10 ms old command. Only stale steps take this form, so a lockstep run's samples are eq.
12's bit for bit. (A saturated step is unusable either way: τ_j is not what the drive applied.)

Encoder noise. Measured q̇_i = q̇_i^true + ε_i (σ [rad/s], independent per step) puts
(ε_{i+1} − ε_i)/T into q̈_g,i (√2 σ/T: 1.4 rad/s² for σ = 1e-3 rad/s at 1 kHz, as large as the
acceleration error learning must remove) and −M̂ times the same noise into Y_i. One transition
cannot average it out; a window of N transitions does.

Window of N transitions ending at step e (steps i = s … e, s = e − N + 1, all usable)::

    q̄, q̄̇ = (1/N) Σ_i (q_i, q̇_i)                               (mean of the steps' start states)
    q̈_g  = (1/N) Σ_i q̈_g,i = (q̇_{e+1} − q̇_s) / (N T)          (the Gramian estimate over the window)
    Y    = (1/N) Σ_i Y_i,    q̈_d and f likewise                  X = (q̄, q̄̇, q̈_g)

* Noise-free, Y is the window's mean mismatch: f* at its mean state and acceleration up to
  second-order terms in N T (the curvature of f* along the motion).
* The noise of q̈_g and of Y shrinks N-fold (the velocity differences telescope:
  √2 σ / (N T)), with M̂ constant over the window to first order.
* Why start states. The controller queries f at x_k for the torque it holds over [t_k, t_{k+1}],
  so a sample pairs a step's mismatch with the step's start state (the paper's X, N = 1). The
  mean of the window's start states keeps that convention: it lies half a step before the
  window's centre, as x_k lies half a step before its step's. (The time mean of the state, at
  the centre, made the worst joint's error 2.3x larger on four arms: the compensation then lags
  half a step where f* turns fast, e.g. friction at a velocity reversal.)
* X's velocity noise (1/N) Σ ε_i shares −σ²/N with q̇_{e+1} − q̇_s: a correlation of −1/√(2N)
  with q̈_g's noise (−0.71 for one transition), and a spurious gain of Y on X's velocity noise
  of M̂/(N T), N-fold smaller than the paper's M̂/T.

Every step e gets one sample (a sliding window), so a controller learning from every k-th
sample sees the same indices for any N. Sample e is complete when x_{e+1} is measured, as the
single-transition sample e is: the controller's sample delay keeps its meaning. A window with an
unusable transition, or reaching before the first transition seen, is unusable.
"""

from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from fl_learning.feedback_linearization import learning_target
from fl_learning.gramian import gramian_acceleration
from fl_learning.robot_model import RobotModel
from fl_learning.validation import finite_vector

BEFORE_FIRST = 'window reaches before the first transition'


@dataclass(frozen=True)
class SampleValues:
    """The numbers of a sample (one transition, or a window's mean): arrays (n,).

    q [rad] and qd [rad/s]: the (mean) start state; qdd_desired, qdd_gramian [rad/s²];
    compensation and target Y [N m].
    """

    q: np.ndarray
    qd: np.ndarray
    qdd_desired: np.ndarray
    qdd_gramian: np.ndarray
    compensation: np.ndarray
    target: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """The GP input X = (q̄, q̄̇, q̈_g), (3n,)."""
        return np.concatenate([self.q, self.qd, self.qdd_gramian])

    def packed(self) -> np.ndarray:
        """The six fields as rows of one (6, n) array, in field order."""
        return np.array((self.q, self.qd, self.qdd_desired, self.qdd_gramian, self.compensation,
                         self.target))

    @classmethod
    def unpack(cls, rows: np.ndarray) -> 'SampleValues':
        """Inverse of :meth:`packed`."""
        return cls(*rows)


def transition_values(model: RobotModel, q_k: np.ndarray, qd_k: np.ndarray, q_next: np.ndarray,
                      qd_next: np.ndarray, qdd_desired: np.ndarray, compensation: np.ndarray,
                      period: float, stale_effort: Optional[np.ndarray] = None) -> SampleValues:
    """One transition's sample: its start state x_k, q̈_g,k (eqs. 19–21) and Y_k (eq. 12, or
    with ``stale_effort`` — the τ_j of a command computed at an older state — the stale form of
    the module docstring).

    :param period: T [s] of the transition.
    :raises ValueError: on non-finite or mis-shaped arrays, or a non-positive period.
    """
    qdd_gramian = gramian_acceleration(q_k, qd_k, q_next, qd_next, period)
    if stale_effort is None:
        target = learning_target(model, q_k, qdd_desired, qdd_gramian, compensation)
    else:
        target = (finite_vector('stale_effort', stale_effort, model.n)
                  - model.inverse_dynamics(q_k, qd_k, qdd_gramian))
    return SampleValues(np.asarray(q_k, float), np.asarray(qd_k, float), np.asarray(qdd_desired, float),
                        qdd_gramian, np.asarray(compensation, float), target)


@dataclass(frozen=True)
class Sample:
    """The sample of the window ending at step ``index``; ``values`` None when unusable."""

    index: int
    steps: int
    values: Optional[SampleValues]
    reason: str = ''

    @property
    def usable(self) -> bool:
        return self.values is not None

    @property
    def x(self) -> Optional[np.ndarray]:
        """The GP input (3n,), None when unusable."""
        return None if self.values is None else self.values.x

    @property
    def y(self) -> Optional[np.ndarray]:
        """The target Y (n,) [N m], None when unusable."""
        return None if self.values is None else self.values.target


def in_sampled_window(index: int, stride: int, steps: int) -> bool:
    """Transition ``index`` is in the window of ``steps`` transitions of a sample ending at a
    step e ≡ 0 (mod ``stride``): e − steps < index ≤ e for such an e."""
    return (-index) % stride < steps


class SampleWindow:
    """Sliding windows of ``steps`` transitions: one sample per transition index, once complete.

    Transitions may arrive in any order; each index is taken once. Indices
    more than ``horizon`` behind the newest are forgotten, and one arriving that late is ignored.
    """

    def __init__(self, steps: int, horizon: int) -> None:
        if not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ValueError(f'steps must be an integer >= 1, got {steps!r}')
        if horizon < steps:
            raise ValueError(f'horizon must be >= steps ({steps}), got {horizon}')
        self.steps = int(steps)
        self.horizon = int(horizon)
        self._known: Dict[int, Tuple[Optional[SampleValues], Optional[np.ndarray], str]] = {}
        self._first: Optional[int] = None
        self._oldest = 0     # no index below it is held (forgetting is amortised O(1) per add)
        self._newest = -1

    def __len__(self) -> int:
        """Transitions held."""
        return len(self._known)

    def add(self, index: int, values: Optional[SampleValues], reason: str = '') -> List[Sample]:
        """Transition ``index`` (``values`` None: unusable for ``reason``); the windows it completes.

        :raises ValueError: if ``index`` was already added.
        """
        if index in self._known:
            raise ValueError(f'transition {index} was already added')
        if self._first is None:
            self._first = self._oldest = index
        if index < self._oldest:
            return []
        packed = values.packed() if values is not None and self.steps > 1 else None
        self._known[index] = (values, packed, reason)
        self._newest = max(self._newest, index)
        # The known run around index: start … stop, as far as a window through index reaches.
        lowest, highest = max(index - self.steps + 1, self._first), index + self.steps - 1
        start = stop = index
        while start > lowest and start - 1 in self._known:
            start -= 1
        while stop < highest and stop + 1 in self._known:
            stop += 1
        completed = [self._sample(end) for end in range(index, stop + 1)
                     if max(end - self.steps + 1, self._first) >= start]
        while self._oldest < self._newest - self.horizon:
            self._known.pop(self._oldest, None)
            self._oldest += 1
        return completed

    def _sample(self, end: int) -> Sample:
        """The sample ending at ``end``, all of whose transitions are known."""
        if end - self.steps + 1 < self._first:
            return Sample(end, self.steps, None, BEFORE_FIRST)
        members = range(end - self.steps + 1, end + 1)
        parts = [self._known[i] for i in members]
        unusable = next((reason for values, _, reason in parts if values is None), None)
        if unusable is not None:
            return Sample(end, self.steps, None, unusable)
        if self.steps == 1:
            return Sample(end, 1, parts[0][0])
        mean = np.array([packed for _, packed, _ in parts]).mean(axis=0)
        return Sample(end, self.steps, SampleValues.unpack(mean))
