"""Linear MPC on the feedback-linearised arm (paper section 4.2), solved with OSQP.

Under exact feedback linearisation every joint is an independent double integrator driven by its
desired acceleration u = q̈_d (eqs. 16-17); the MPC plans u over N steps of one period T
minimising J = α J_t + γ J_s (eqs. 23-25) under the limits of eqs. (26)-(28). The QP of one joint
is in ``fl_mpc.qp`` (condensed, slack, units); this module solves it for every joint.

Structure exploited (each step measured by ``python -m bench mpc``):

* Joints are independent and share P and A: each joint is its own small QP (N inputs, 2N slacks)
  with its own OSQP workspace, set up once; per solve only q, l, u are updated.
* Unconstrained shortcut: the minimiser ignoring the bounds (one product with the shared H⁻¹,
  all joints at once) is the exact optimum whenever it satisfies them. Tracking inside the
  limits, the common case, then costs no ADMM iteration at all.
* Certified active sets: for a joint with active bounds, the previous solution's active set
  (shifted one period) is tried first by one equality-constrained solve; while the active set
  persists (a joint held at a bound, inputs saturated during a recovery) that is the exact
  optimum again. Otherwise OSQP runs, warm-started from the previous solution shifted one period
  (or from its own unfinished iterate), and every ``polish_interval`` ADMM iterations its
  iterate's active set is tried the same way. Every candidate is accepted only if it satisfies
  the KKT conditions of the full QP (``MpcQp.active_set_step``), so a guess can never return a
  wrong plan. ADMM alone needs thousands of iterations when the active set changes with large
  multipliers (an exact L1 slack penalty, a far reference); the certified solves end most of them.

A joint is *solved* when a candidate is certified or OSQP reports ``solved``; otherwise the caller
falls back (``fl_mpc.pipeline``). ``max_iter`` bounds the ADMM work per joint and solve when the
joint's last solve found a solution (good multipliers to start from); otherwise (start-up, a
start outside the bounds, the solve after a failure) the bound is ``cold_max_iter``: spending
more time then beats a chain of fallbacks, whose open-loop plans let the arm drift (measured in
``bench mpc``). An unfinished iterate is kept and continued at the next solve.

Defaults (horizon N = 20, i.e. 0.1 s at 200 Hz; weights; OSQP settings): chosen by ``bench mpc``.
"""

import signal
import time
from dataclasses import asdict, dataclass, field
from typing import List, Optional, Tuple

import numpy as np
import osqp

from fl_mpc.limits import MpcLimits
from fl_mpc.qp import ROW_BLOCKS, VARIABLE_BLOCKS, MpcQp, MpcWeights


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP settings of the MPC (values chosen by ``bench mpc``).

    ``adaptive_rho_interval`` is fixed (never 0): with 0, OSQP times its own setup to decide when
    to adapt ρ, which makes the iterates depend on the wall clock; a fixed interval keeps every
    solve deterministic. OSQP's ``time_limit`` stays at its default (1e10 s, in effect off) for
    the same reason; ``max_iter`` bounds the work. OSQP's polishing is off: ``MpcQp.active_set_step``
    does the same from OSQP's iterate and certifies the result (OSQP's own polishing also prints
    to stdout whatever ``verbose`` says).
    """

    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 200          # per joint and solve, warm-started from a solution
    cold_max_iter: int = 4000    # per joint and solve, when its last solve found no solution
    check_termination: int = 5
    rho: float = 0.1
    adaptive_rho_interval: int = 25
    scaling: int = 10

    def __post_init__(self) -> None:
        if not (self.eps_abs >= 0.0 and self.eps_rel >= 0.0 and self.eps_abs + self.eps_rel > 0.0):
            raise ValueError(f'eps_abs, eps_rel must be >= 0 and not both 0, got '
                             f'{self.eps_abs}, {self.eps_rel}')
        for name in ('max_iter', 'cold_max_iter', 'check_termination', 'adaptive_rho_interval'):
            if getattr(self, name) < 1:
                raise ValueError(f'{name} must be >= 1, got {getattr(self, name)}')
        if not self.rho > 0.0:
            raise ValueError(f'rho must be > 0, got {self.rho}')

    def solver_kwargs(self) -> dict:
        """Keyword arguments of ``osqp.OSQP.setup``."""
        kwargs = {**asdict(self), 'verbose': False, 'warm_starting': True, 'polishing': False}
        del kwargs['cold_max_iter']
        return kwargs


@dataclass(frozen=True)
class MpcConfig:
    """Period, horizon, weights and solver strategy of the MPC."""

    period: float = 0.005               # T [s], 200 Hz
    horizon: int = 20                   # N steps
    weights: MpcWeights = field(default_factory=MpcWeights)
    solver: OsqpSettings = field(default_factory=OsqpSettings)
    unconstrained_shortcut: bool = True  # exact optimum without OSQP when no bound is active
    certified_active_sets: bool = True   # reuse / polish active sets, KKT-certified
    polish_interval: int = 100           # ADMM iterations between certification attempts

    def __post_init__(self) -> None:
        if not (np.isfinite(self.period) and self.period > 0.0):
            raise ValueError(f'period must be > 0 s, got {self.period}')
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f'horizon must be an int >= 1, got {self.horizon!r}')
        if self.polish_interval < 1:
            raise ValueError(f'polish_interval must be >= 1, got {self.polish_interval}')


@dataclass(frozen=True)
class MpcSolution:
    """One solve of the MPC for all joints.

    ``qdd`` holds each solved joint's plan, within the hard bounds; an unsolved joint's column is
    zero (the caller decides its fallback, see ``fl_mpc.pipeline``). ``method`` says per joint
    how it ended: ``unconstrained``, ``active set reused``, ``polished`` (OSQP iterate's active
    set certified), ``osqp`` (OSQP ``solved`` to its tolerances) or OSQP's status text if unsolved.
    """

    qdd: np.ndarray            # (N, n) planned u_0 … u_{N-1} [rad/s²]
    solved: np.ndarray         # (n,) bool
    iterations: np.ndarray     # (n,) ADMM iterations per joint
    method: Tuple[str, ...]    # (n,)
    solve_time_us: float       # wall clock of the whole solve (vectors, candidates, OSQP) [µs]
    primal: np.ndarray         # (n, 3N) QP solution per joint, in the QP's units (fl_mpc.qp)


class Mpc:
    """The MPC for n joints: OSQP workspaces set up once, warm-started from the previous solve.

    Stateful (warm starts) and deterministic: the same sequence of ``solve`` calls after
    construction or ``reset`` gives bit-identical solutions.
    """

    def __init__(self, limits: MpcLimits, config: MpcConfig = MpcConfig()) -> None:
        self.limits, self.config = limits, config
        self.qp = MpcQp(config.period, config.horizon, config.weights, limits)
        self.reset()

    @property
    def n_joints(self) -> int:
        return self.limits.n_joints

    @property
    def period(self) -> float:
        return self.config.period

    @property
    def horizon(self) -> int:
        return self.config.horizon

    def reset(self) -> None:
        """Forget the previous solution and set the OSQP workspaces up afresh (ρ included)."""
        self._primal = np.zeros((self.n_joints, self.qp.n_variables))
        self._dual = np.zeros((self.n_joints, self.qp.n_constraints))
        self._solved = np.zeros(self.n_joints, dtype=bool)
        kwargs = self.config.solver.solver_kwargs()
        self._solvers: List[osqp.OSQP] = []
        for _ in range(self.n_joints):
            solver = osqp.OSQP()
            solver.setup(self.qp.P, np.zeros(self.qp.n_variables), self.qp.A,
                         np.full(self.qp.n_constraints, -np.inf),
                         np.full(self.qp.n_constraints, np.inf), **kwargs)
            self._solvers.append(solver)

    def solve(self, q0: np.ndarray, qd0: np.ndarray, qdd_prev: np.ndarray, q_ref: np.ndarray,
              qd_ref: Optional[np.ndarray] = None,
              deadline_ns: Optional[int] = None) -> MpcSolution:
        """Plan N inputs for every joint from the state x₀ at the start of the horizon.

        :param q0, qd0: state at the start of the horizon, (n,) [rad, rad/s].
        :param qdd_prev: input u_{-1} applied over the period ending at that instant, (n,) [rad/s²].
        :param q_ref: desired positions at the N predicted steps (one period apart, the first one
            period after x₀), (N, n) [rad].
        :param qd_ref: desired velocities at the same steps (N, n) [rad/s]; required when the
            velocity weight is > 0, otherwise ignored.
        :param deadline_ns: ``time.perf_counter_ns()`` after which no further ADMM chunk starts
            (a realtime planner's time budget; None: the iteration budgets alone). The joints
            left unsolved keep their iterate for the next solve. A deadline makes the result
            depend on the machine's speed, which a lockstep run must not.
        """
        q0, qd0, qdd_prev, q_ref, qd_ref = self._validated(q0, qd0, qdd_prev, q_ref, qd_ref)
        start = time.perf_counter_ns()
        q, lower, upper = self.qp.vectors(q0, qd0, qdd_prev, q_ref, qd_ref)
        primal, dual = self.qp.unconstrained(q)
        if self.config.unconstrained_shortcut:
            solved = self.qp.feasible(primal, lower, upper)
        else:
            solved = np.zeros(self.n_joints, dtype=bool)
        iterations = np.zeros(self.n_joints, dtype=int)
        method = ['unconstrained' if s else '' for s in solved]
        for j in np.flatnonzero(~solved):
            primal[j], dual[j], solved[j], iterations[j], method[j] = self._solve_joint(
                j, q[j], lower[j], upper[j], deadline_ns)
        self._primal, self._dual, self._solved = primal, dual, solved
        plan = self.limits.clip_acceleration(self.qp.accelerations(primal))
        qdd = np.where(solved, plan, 0.0)
        elapsed_us = (time.perf_counter_ns() - start) * 1e-3
        return MpcSolution(qdd, solved.copy(), iterations, tuple(method), elapsed_us, primal.copy())

    def _solve_joint(self, j: int, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                     deadline_ns: Optional[int]) -> Tuple[np.ndarray, np.ndarray, bool, int, str]:
        """Joint j's QP: certified previous active set, else OSQP with certified polishing
        (chunks of ADMM iterations until the budget or ``deadline_ns``)."""
        # A solution is advanced one period; an unfinished iterate is continued as it is.
        if self._solved[j]:
            x = self.qp.shift(self._primal[j], VARIABLE_BLOCKS)
            y = self.qp.shift(self._dual[j], ROW_BLOCKS)
        else:
            x, y = self._primal[j], self._dual[j]
        certify = self.config.certified_active_sets
        if certify:
            x_new, y_new, optimal = self.qp.active_set_step(q, lower, upper, x, y)
            if optimal:
                return x_new, y_new, True, 0, 'active set reused'
        settings = self.config.solver
        budget = settings.max_iter if self._solved[j] else settings.cold_max_iter
        solver = self._solvers[j]
        solver.update(q=q, l=lower, u=upper)
        solver.warm_start(x=x, y=y)
        iterations, status = 0, ''
        while iterations < budget:
            if deadline_ns is not None and time.perf_counter_ns() >= deadline_ns:
                status = 'out of time'
                break
            chunk = min(self.config.polish_interval, budget - iterations) if certify else budget
            solver.update_settings(max_iter=chunk)
            result = solve_passing_interrupts(solver)
            iterations += result.info.iter
            status = result.info.status
            if not (np.isfinite(result.x).all() and np.isfinite(result.y).all()):
                break
            x, y = result.x, result.y
            if certify:
                x_new, y_new, optimal = self.qp.active_set_step(q, lower, upper, x, y)
                if optimal:
                    return x_new, y_new, True, iterations, 'polished'
            if result.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
                return x, y, True, iterations, 'osqp'
        return x, y, False, iterations, status

    def _validated(self, q0, qd0, qdd_prev, q_ref, qd_ref):
        n, horizon = self.n_joints, self.horizon
        arrays = {'q0': (q0, (n,)), 'qd0': (qd0, (n,)), 'qdd_prev': (qdd_prev, (n,)),
                  'q_ref': (q_ref, (horizon, n))}
        if qd_ref is None:
            if self.config.weights.velocity > 0.0:
                raise ValueError('qd_ref is required when the velocity weight is > 0')
            qd_ref = np.zeros((horizon, n))
        arrays['qd_ref'] = (qd_ref, (horizon, n))
        out = []
        for name, (value, shape) in arrays.items():
            array = np.asarray(value, dtype=float)
            if array.shape != shape:
                raise ValueError(f'{name} must have shape {shape}, got {array.shape}')
            if not np.isfinite(array).all():
                raise ValueError(f'{name} must be finite, got {array}')
            out.append(array)
        return tuple(out)


def solve_passing_interrupts(solver: osqp.OSQP):
    """``solver.solve()``, with a SIGINT that came during it raised again afterwards.

    OSQP installs its own SIGINT handler while it solves and ends the solve with status
    ``interrupted``, so the process's handler would never see the signal and a node asked to
    stop during a solve would keep running. Raising it again hands it to whatever handler the
    process has (fl_learning.stop_request in the nodes, KeyboardInterrupt in a script).
    """
    result = solver.solve(raise_error=False)
    if result.info.status_val == osqp.SolverStatus.OSQP_SIGINT:
        signal.raise_signal(signal.SIGINT)
    return result
