"""One control period of the arm's motion with the torque held constant (zero-order hold).

The plant's state x = (q, q̇) follows q̈ = a(q, q̇) = M(q)⁻¹ (τ_k − τ_f(q̇) − η(q, q̇)) with τ_k held
over [t_k, t_k + T). Two integrators advance it by one period T:

``zoh_exact``  the acceleration is evaluated once, a_k = a(q_k, q̇_k), and held over the step; the
    double-integrator update is then exact (eq. 17):  q_{k+1} = q_k + T q̇_k + T²/2 a_k,
    q̇_{k+1} = q̇_k + T a_k. It is the idealised plant in which the Gramian estimate equals a_k
    exactly (explicit Euler in q̇, so it is only stable while T·eig(M⁻¹ ∂τ_f/∂q̇) < 2).

``rk4``  the classical 4th-order Runge-Kutta method on s equal sub-steps h = T/s of the continuous
    dynamics (the realistic plant; a varies within the step). Local error O(h⁵), stable for real
    eigenvalues of the velocity Jacobian with h |λ| < 2.78.

Both return the start-of-step acceleration a_k as well (rk4 gets it free from its first stage).
Units: T [s], q [rad], q̇ [rad/s], q̈ [rad/s²].
"""

from typing import Callable

import numba
import numpy as np

from fl_learning.double_integrator import step as double_integrator_step

Acceleration = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""a(q, q̇) → q̈ with the held torque baked in."""

Step = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(q_{k+1}, q̇_{k+1}, a_k)."""


def zoh_exact(acceleration: Acceleration, q: np.ndarray, qd: np.ndarray, period: float,
              substeps: int = 1) -> Step:
    """Acceleration at t_k held over the step, exact double-integrator update (``substeps`` unused)."""
    qdd = acceleration(q, qd)
    q_next, qd_next = double_integrator_step(q, qd, qdd, period)
    return q_next, qd_next, qdd


def rk4(acceleration: Acceleration, q: np.ndarray, qd: np.ndarray, period: float, substeps: int) -> Step:
    """Classical RK4 on ``substeps`` equal sub-steps h of ẋ = (q̇, a(q, q̇)), in the second-order
    form: stage i evaluates a_i at (q_i, q̇_i), and the position stages use the velocity stages::

        (q_1, q̇_1) = (q, q̇),   (q_{i+1}, q̇_{i+1}) = (q + c_i q̇_i, q̇ + c_i a_i),  c = (h/2, h/2, h)
        q ← q + h/6 (q̇_1 + 2 (q̇_2 + q̇_3) + q̇_4),   q̇ ← q̇ + h/6 (a_1 + 2 (a_2 + a_3) + a_4)

    The bookkeeping between two evaluations of a is one compiled call (:func:`_rk4_stage`): as
    NumPy expressions it cost about as much as the arm's dynamics (the plant runs 16 stages per
    step)."""
    h = period / substeps
    work = np.empty((_STAGE_ROWS, q.shape[0]))
    work[0] = work[2] = q
    work[1] = work[3] = qd
    q_stage, qd_stage = work[2], work[3]
    qdd_start = None
    for _ in range(substeps):
        for stage in range(4):
            qdd = acceleration(q_stage, qd_stage)
            if qdd_start is None:
                qdd_start = np.array(qdd, dtype=float)
            _rk4_stage(work, np.asarray(qdd, dtype=float), stage, h)
    return work[0].copy(), work[1].copy(), qdd_start


#: Rows of rk4's work array: q, q̇, the stage point (q_i, q̇_i), then q̇_1..4 and a_1..4.
_STAGE_ROWS = 12


@numba.njit(cache=True)
def _rk4_stage(work: np.ndarray, qdd: np.ndarray, stage: int, h: float) -> None:
    """Record stage ``stage``'s q̇_i and a_i = ``qdd``, then move the stage point on (the next
    stage's, or the sub-step's end after the 4th), in the order of operations of rk4's formulas."""
    n = work.shape[1]
    for j in range(n):
        work[4 + stage, j] = work[3, j]
        work[8 + stage, j] = qdd[j]
    if stage < 3:
        c = 0.5 * h if stage < 2 else h
        for j in range(n):
            work[2, j] = work[0, j] + c * work[3, j]
            work[3, j] = work[1, j] + c * qdd[j]
        return
    sixth = h / 6.0
    for j in range(n):
        work[0, j] = work[0, j] + sixth * (work[4, j] + 2.0 * (work[5, j] + work[6, j]) + work[7, j])
        work[1, j] = work[1, j] + sixth * (work[8, j] + 2.0 * (work[9, j] + work[10, j]) + work[11, j])
        work[2, j] = work[0, j]
        work[3, j] = work[1, j]


INTEGRATORS: dict[str, Callable[..., Step]] = {'zoh_exact': zoh_exact, 'rk4': rk4}
