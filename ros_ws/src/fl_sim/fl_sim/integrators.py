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

:func:`zoh_exact` and :func:`rk4` take any a(q, q̇) from Python. :func:`zoh_exact_chain` and
:func:`rk4_chain` are the same methods, in the same order of operations, for the arm's
a = ABA(q, q̇, τ_k − τ_f(q̇)) (:mod:`fl_sim.chain_dynamics`, :func:`fl_sim.friction.friction_into`):
the whole period is one compiled call.
"""

from typing import Callable

import numba
import numpy as np

from fl_learning.double_integrator import step as double_integrator_step
from fl_sim.chain_dynamics import aba, workspace
from fl_sim.friction import friction_into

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

#: Rows of the ``out`` array of the compiled integrators: q_{k+1}, q̇_{k+1}, a_k, τ_f(q̇_k).
CHAIN_ROWS = 4


@numba.njit(cache=True)
def _chain_acceleration(joints: np.ndarray, gravity: np.ndarray, friction: np.ndarray | None,
                        tau: np.ndarray, q: np.ndarray, qd: np.ndarray, torque_friction: np.ndarray,
                        qdd: np.ndarray, load: np.ndarray, work: np.ndarray) -> None:
    """qdd = ABA(q, q̇, τ − τ_f(q̇)), and τ_f(q̇) into ``torque_friction`` (zeros if ``friction`` is
    None); ``load`` (n,) receives τ − τ_f, ``work`` is :func:`aba`'s."""
    if friction is None:
        torque_friction[:] = 0.0
    else:
        friction_into(friction, qd, torque_friction)
    for j in range(q.shape[0]):
        load[j] = tau[j] - torque_friction[j]
    aba(joints, gravity, q, qd, load, qdd, work)


@numba.njit(cache=True)
def zoh_exact_chain(joints: np.ndarray, gravity: np.ndarray, friction: np.ndarray | None,
                    tau: np.ndarray, q: np.ndarray, qd: np.ndarray, period: float, out: np.ndarray) -> None:
    """:func:`zoh_exact` of the arm: ``out`` (CHAIN_ROWS, n) gets q_{k+1}, q̇_{k+1}, a_k, τ_f(q̇_k).

    ``joints``, ``gravity``: :class:`fl_sim.chain_dynamics.SerialChain`'s; ``friction``:
    :attr:`fl_sim.friction.FrictionParameters.coefficients`, or None without friction; τ_k ``tau``
    [N m] held over the period T = ``period`` [s]."""
    n = q.shape[0]
    _chain_acceleration(joints, gravity, friction, tau, q, qd, out[3], out[2], np.empty(n), workspace(n))
    for j in range(n):
        out[0, j] = q[j] + period * qd[j] + 0.5 * period**2 * out[2, j]
        out[1, j] = qd[j] + period * out[2, j]


@numba.njit(cache=True)
def rk4_chain(joints: np.ndarray, gravity: np.ndarray, friction: np.ndarray | None, tau: np.ndarray,
              q: np.ndarray, qd: np.ndarray, period: float, substeps: int, out: np.ndarray) -> None:
    """:func:`rk4` of the arm on ``substeps`` sub-steps (arguments as :func:`zoh_exact_chain`'s)."""
    n = q.shape[0]
    h = period / substeps
    work = workspace(n)
    stages = np.empty((_STAGE_ROWS, n))
    stages[0] = stages[2] = q
    stages[1] = stages[3] = qd
    qdd, torque_friction, load = np.empty(n), np.empty(n), np.empty(n)
    for substep in range(substeps):
        for stage in range(4):
            _chain_acceleration(joints, gravity, friction, tau, stages[2], stages[3], torque_friction, qdd,
                                load, work)
            if substep == 0 and stage == 0:
                out[2] = qdd
                out[3] = torque_friction
            _rk4_stage(stages, qdd, stage, h)
    out[0] = stages[0]
    out[1] = stages[1]
