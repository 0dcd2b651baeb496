"""MPC (fl_mpc): formulations, OSQP settings, call overhead, horizon and smoothness weight.

Every figure comes from closed loops of the pipelined planner (fl_mpc.pipeline) on the 7-joint
double integrator at 1 kHz with the MPC at 200 Hz, against the iiwa 7 data-sheet limits (5 %
margin, ±10 rad/s²), on three workloads:

* ``paper``: the paper's task (fl_mpc.reference.SinusoidalReference.paper_task) from rest; no
  bound is ever active, the operating case.
* ``limits``: sinusoids whose range exceeds the position bounds by 5 %, at half the velocity
  limit, starting just outside them: position, velocity and input bounds become active and
  inactive all the time, the constrained case.
* ``paper, mismatch`` / ``paper, noise``: the same with the arm's acceleration off the command
  (imperfect linearisation) / with encoder-like noise on the measured state.
* ``recovery``: every joint starts beyond its upper position bound, moving outwards (joints 1 and 3
  faster than their velocity bound), with a reference held 0.1 rad inside: a cold start on an
  infeasible state.

Solve times are the MPC's wall clock per period (all 7 joints), as the node will see them.
"""

import time
from typing import Callable, Dict, Optional

import numpy as np
import osqp
import scipy.sparse as sp
from fl_mpc.limits import MpcLimits
from fl_mpc.mpc import Mpc, MpcConfig, MpcSolution, OsqpSettings
from fl_mpc.pipeline import PipelinedPlanner, PlanStatus
from fl_mpc.qp import MpcQp, MpcWeights
from fl_mpc.reference import (DEG, IIWA7_POSITION_LIMIT_DEG, IIWA7_VELOCITY_LIMIT_DEG_S,
                              SinusoidalReference, TrajectoryReference)
from fl_mpc.simulation import run_on_double_integrator

from bench.common import print_table, summary_us, time_calls_us

N_JOINTS = 7
PERIOD = 0.005


def iiwa_limits() -> MpcLimits:
    q_max = DEG * np.array(IIWA7_POSITION_LIMIT_DEG)
    qd_max = DEG * np.array(IIWA7_VELOCITY_LIMIT_DEG_S)
    return MpcLimits.from_ranges(-q_max, q_max, qd_max, np.full(N_JOINTS, 10.0), margin=0.05)


LIMITS = iiwa_limits()


def workload(name: str):
    """(reference, q0, q̇0, acceleration error or None, measurement or None) of a workload."""
    lim = LIMITS
    if name == 'paper':
        reference = SinusoidalReference.paper_task()
        return reference, reference.initial, np.zeros(N_JOINTS), None, None
    if name == 'paper, noise':
        # Encoder-like noise on what the MPC measures: σ = 1e-5 rad, 1e-3 rad/s (seeded).
        reference, rng = SinusoidalReference.paper_task(), np.random.default_rng(0)
        return reference, reference.initial, np.zeros(N_JOINTS), None, \
            lambda q, qd: (q + 1e-5 * rng.standard_normal(q.size),
                           qd + 1e-3 * rng.standard_normal(qd.size))
    if name == 'paper, mismatch':
        # The arm before learning: 20 % less acceleration than commanded plus a gravity-like
        # bias of up to 1 rad/s² (what imperfect feedback linearisation leaves).
        reference = SinusoidalReference.paper_task()
        return reference, reference.initial, np.zeros(N_JOINTS), \
            lambda q, qd, qdd: -0.2 * qdd + np.sin(q), None
    if name == 'limits':
        amplitude = 1.05 * 0.5 * (lim.q_max - lim.q_min)
        frequency = 0.5 * lim.qd_max / amplitude / (2 * np.pi)
        reference = SinusoidalReference(-amplitude, amplitude, frequency)
        return reference, reference.initial, np.zeros(N_JOINTS), None, None
    if name == 'recovery':
        target = lim.q_max - 0.1
        reference = TrajectoryReference(np.array([0.0, 1.0]), np.vstack([target, target]),
                                        np.zeros((2, N_JOINTS)))
        q0 = lim.q_max + np.array([0.05, 0.02, 0.0, 0.05, 0.0, 0.02, 0.01])
        qd0 = np.where(np.isin(np.arange(N_JOINTS), [0, 2]), 1.1 * lim.qd_max, 0.2)
        return reference, q0, qd0, None, None
    raise ValueError(f'unknown workload {name!r}')


def closed_loop(mpc, name: str, duration: float) -> Dict[str, float]:
    """Run ``mpc`` on a workload; solve time, iterations, unsolved share, tracking, violations."""
    reference, q0, qd0, error, measurement = workload(name)
    planner = PipelinedPlanner(mpc, reference.preview)
    run = run_on_double_integrator(planner, q0, qd0, duration, acceleration_error=error,
                                   measurement=measurement)
    times = summary_us(np.array([c.solve_time_us for c in run.commands]))
    iterations = np.array([c.iterations for c in run.commands])
    joint_status = np.array([c.joint_status for c in run.commands])
    after = run.t >= 1.0
    q_ref = reference.preview(run.t[after])[0]
    lim = LIMITS
    position_excess = np.maximum(np.maximum(run.q - lim.q_max, lim.q_min - run.q), 0.0)
    velocity_excess = np.maximum(np.maximum(run.qd - lim.qd_max, lim.qd_min - run.qd), 0.0)
    return {'p50_us': times['p50_us'], 'p99_us': times['p99_us'], 'max_us': times['max_us'],
            'iterations_p50': float(np.percentile(iterations, 50)),
            'iterations_p99': float(np.percentile(iterations, 99)),
            'unsolved': float(np.mean(joint_status != PlanStatus.SOLVED)),
            'rms_after_1s': float(np.sqrt(np.mean((run.q[after] - q_ref)**2))),
            'position_excess_after_1s': float(position_excess[after].max()),
            'velocity_excess_after_1s': float(velocity_excess[after].max()),
            'roughness': float(np.sqrt(np.mean(np.diff([c.qdd for c in run.commands], axis=0)**2)))}


class StackedMpc:
    """All joints in one OSQP problem (block diagonal), either the condensed QP of fl_mpc.qp or a
    naive sparse one in SI units with the states as variables. Same cost, bounds and slack as
    fl_mpc.mpc.Mpc, same OsqpSettings; warm start: OSQP's own (the previous solution, unshifted).
    The alternatives the benchmark compares with; duck-types the Mpc interface the planner uses."""

    def __init__(self, limits: MpcLimits, config: MpcConfig, sparse_si: bool) -> None:
        self.limits, self.config, self.sparse_si = limits, config, sparse_si
        self.qp = MpcQp(config.period, config.horizon, config.weights, limits)
        self.n_joints, self.period, self.horizon = limits.n_joints, config.period, config.horizon
        p_joint, a_joint = self._sparse_si_matrices() if sparse_si else (self.qp.P, self.qp.A)
        self._per_joint = p_joint.shape[0]
        self._p = sp.block_diag([p_joint] * self.n_joints, format='csc')
        self._a = sp.block_diag([a_joint] * self.n_joints, format='csc')
        self.reset()

    def reset(self) -> None:
        settings = {**self.config.solver.solver_kwargs(), 'max_iter': 4000}
        self._solver = osqp.OSQP()
        self._solver.setup(self._p, np.zeros(self._p.shape[0]), self._a,
                           np.full(self._a.shape[0], -np.inf), np.full(self._a.shape[0], np.inf),
                           **settings)

    def _sparse_si_matrices(self):
        """x = [u (N), q (N), q̇ (N), s (N), σ (N)]; rows: dynamics (2N, equalities), u box,
        q ≥ q_m - s, q ≤ q_M + s, q̇ ≥ q̇_m - σ/T, q̇ ≤ q̇_M + σ/T, s ≥ 0, σ ≥ 0 (all SI)."""
        n, t, w = self.horizon, self.period, self.config.weights
        eye, zero, shift = sp.eye(n), sp.csc_matrix((n, n)), sp.eye(n, k=-1)
        diff = eye - shift
        p = sp.block_diag([2 * w.smoothness * diff.T @ diff, 2 * w.position * eye,
                           2 * w.velocity * eye, 2 * w.slack_l2 * eye, 2 * w.slack_l2 * eye])
        rows = [[-0.5 * t**2 * eye, eye - shift, -t * shift, zero, zero],
                [-t * eye, zero, eye - shift, zero, zero],
                [eye, zero, zero, zero, zero],
                [zero, eye, zero, eye, zero], [zero, eye, zero, -eye, zero],
                [zero, zero, eye, zero, eye / t], [zero, zero, eye, zero, -eye / t],
                [zero, zero, zero, eye, zero], [zero, zero, zero, zero, eye]]
        return sp.triu(p).tocsc(), sp.bmat(rows, format='csc')

    def _sparse_si_vectors(self, q0, qd0, qdd_prev, q_ref, qd_ref):
        n, t, w, lim = self.horizon, self.period, self.config.weights, self.limits
        joints, inf = self.n_joints, np.inf
        first = np.zeros((joints, n))
        linear = np.hstack([first, -2 * w.position * q_ref.T, -2 * w.velocity * qd_ref.T,
                            np.full((joints, 2 * n), w.slack_l1)])
        linear[:, 0] = -2 * w.smoothness * qdd_prev
        eq_q, eq_qd = first.copy(), first.copy()
        eq_q[:, 0], eq_qd[:, 0] = q0 + t * qd0, qd0

        def full(value):
            return np.full((joints, n), value)

        def col(per_joint):
            return np.repeat(per_joint[:, None], n, axis=1)

        lower = np.hstack([eq_q, eq_qd, col(lim.qdd_min), col(lim.q_min), full(-inf),
                           col(lim.qd_min), full(-inf), full(0.0), full(0.0)])
        upper = np.hstack([eq_q, eq_qd, col(lim.qdd_max), full(inf), col(lim.q_max), full(inf),
                           col(lim.qd_max), full(inf), full(inf)])
        return linear, lower, upper

    def solve(self, q0, qd0, qdd_prev, q_ref, qd_ref=None, deadline_ns=None) -> MpcSolution:
        """As Mpc.solve; one OSQP problem for every joint has no per-joint chunks to stop
        between, so ``deadline_ns`` is not applied (the benchmark plans without one)."""
        start = time.perf_counter_ns()
        if self.sparse_si:
            q, lower, upper = self._sparse_si_vectors(q0, qd0, qdd_prev, q_ref, qd_ref)
        else:
            q, lower, upper = self.qp.vectors(q0, qd0, qdd_prev, q_ref, qd_ref)
        self._solver.update(q=q.ravel(), l=lower.ravel(), u=upper.ravel())
        result = self._solver.solve(raise_error=False)
        x = result.x.reshape(self.n_joints, self._per_joint)
        solved = result.info.status_val == osqp.SolverStatus.OSQP_SOLVED and np.isfinite(x).all()
        inputs = x[:, :self.horizon].T / (1.0 if self.sparse_si else self.period**2)
        qdd = self.limits.clip_acceleration(inputs) if solved else np.zeros_like(inputs)
        elapsed = (time.perf_counter_ns() - start) * 1e-3
        return MpcSolution(qdd, np.full(self.n_joints, solved),
                           np.full(self.n_joints, result.info.iter), ('stacked',) * self.n_joints,
                           elapsed, x)


class ColdMpc(Mpc):
    """fl_mpc's strategy with every solve started from zero: what the warm start is worth."""

    def solve(self, *args, **kwargs) -> MpcSolution:
        self._primal[:], self._dual[:], self._solved[:] = 0.0, 0.0, False
        return super().solve(*args, **kwargs)


def formulation_study(durations: Dict[str, float]) -> list:
    """The formulations tried, 7 joints, N = 20, at eps 1e-5 (the accuracy the naive formulation
    needs to track; the chosen default 1e-4 is in the last row and in the settings study)."""
    tight = MpcConfig(solver=OsqpSettings(eps_abs=1e-5, eps_rel=1e-5))

    def per_joint(**flags):
        return lambda: Mpc(LIMITS, MpcConfig(solver=tight.solver, **flags))

    candidates: Dict[str, Callable[[], object]] = {
        'stacked sparse SI (naive)': lambda: StackedMpc(LIMITS, tight, sparse_si=True),
        'stacked condensed': lambda: StackedMpc(LIMITS, tight, sparse_si=False),
        'per joint, OSQP only': per_joint(unconstrained_shortcut=False, certified_active_sets=False),
        'per joint + shortcut': per_joint(certified_active_sets=False),
        'per joint + shortcut + certified': per_joint(),
        'chosen: the latter, defaults': lambda: Mpc(LIMITS),
    }
    rows = []
    for label, factory in candidates.items():
        for name in ('paper', 'limits'):
            rows.append({'formulation': label, 'workload': name,
                         **closed_loop(factory(), name, durations[name])})
    return rows


def settings_study(durations: Dict[str, float]) -> list:
    """OSQP settings and strategy parameters, one at a time from the defaults."""
    default = OsqpSettings()

    def with_settings(**changes):
        return lambda: Mpc(LIMITS, MpcConfig(solver=OsqpSettings(**{**default.__dict__, **changes})))

    variants = {
        'defaults': lambda: Mpc(LIMITS),
        'eps 1e-3': with_settings(eps_abs=1e-3, eps_rel=1e-3),
        'eps 1e-5': with_settings(eps_abs=1e-5, eps_rel=1e-5),
        'check_termination 1': with_settings(check_termination=1),
        'check_termination 25': with_settings(check_termination=25),
        'rho 1.0': with_settings(rho=1.0),
        'scaling 0': with_settings(scaling=0),
        'max_iter 100': with_settings(max_iter=100),
        'max_iter 400': with_settings(max_iter=400),
        'cold_max_iter 1000': with_settings(cold_max_iter=1000),
        'polish_interval 25': lambda: Mpc(LIMITS, MpcConfig(polish_interval=25)),
        'polish_interval 200': lambda: Mpc(LIMITS, MpcConfig(polish_interval=200)),
        'slack rho1 1e3': lambda: Mpc(LIMITS, MpcConfig(weights=MpcWeights(slack_l1=1e3))),
        'no warm start': lambda: ColdMpc(LIMITS),
    }
    rows = []
    for label, factory in variants.items():
        for name in ('limits', 'recovery'):
            rows.append({'variant': label, 'workload': name,
                         **closed_loop(factory(), name, durations[name])})
    return rows


def overhead_study(repeat: int) -> list:
    """Python overhead of OSQP calls: 7 per-joint calls against one stacked call."""
    reference = SinusoidalReference.paper_task()
    mpc = Mpc(LIMITS)
    times = PERIOD * np.arange(2, mpc.horizon + 2)
    q_ref, qd_ref = reference.preview(times)
    q, lower, upper = mpc.qp.vectors(reference.initial, np.zeros(N_JOINTS), np.zeros(N_JOINTS),
                                     q_ref, qd_ref)
    rows = []
    for max_iter in (1, 26):
        settings = {**OsqpSettings().solver_kwargs(), 'max_iter': max_iter,
                    'check_termination': 0}
        joints = []
        for j in range(N_JOINTS):
            solver = osqp.OSQP()
            solver.setup(mpc.qp.P, q[j], mpc.qp.A, lower[j], upper[j], **settings)
            joints.append(solver)
        stacked = osqp.OSQP()
        stacked.setup(sp.block_diag([mpc.qp.P] * N_JOINTS, format='csc'), q.ravel(),
                      sp.block_diag([mpc.qp.A] * N_JOINTS, format='csc'), lower.ravel(),
                      upper.ravel(), **settings)

        def per_joint():
            for j, solver in enumerate(joints):
                solver.update(q=q[j], l=lower[j], u=upper[j])
                solver.solve(raise_error=False)

        def one_stacked():
            stacked.update(q=q.ravel(), l=lower.ravel(), u=upper.ravel())
            stacked.solve(raise_error=False)

        for label, call in (('7 per-joint calls', per_joint), ('1 stacked call', one_stacked)):
            rows.append({'calls': label, 'admm_iterations': max_iter,
                         **summary_us(time_calls_us(call, repeat))})
    candidate_rows = {
        'shortcut (vectors + H⁻¹ + check)': lambda: mpc.solve(reference.initial,
                                                              np.zeros(N_JOINTS),
                                                              np.zeros(N_JOINTS), q_ref, qd_ref),
        'one certified active-set step': lambda: mpc.qp.active_set_step(
            q[0], lower[0], upper[0], np.zeros(mpc.qp.n_variables),
            np.zeros(mpc.qp.n_constraints)),
    }
    for label, call in candidate_rows.items():
        rows.append({'calls': label, 'admm_iterations': 0, **summary_us(time_calls_us(call, repeat))})
    return rows


def horizon_study(durations: Dict[str, float], horizons) -> list:
    rows = []
    for horizon in horizons:
        config = MpcConfig(horizon=horizon)
        row = {'horizon': horizon}
        for name in ('paper', 'paper, mismatch', 'limits', 'recovery'):
            result = closed_loop(Mpc(LIMITS, config), name, durations[name])
            row[f'{name}: rms'] = result['rms_after_1s']
            if name in ('limits', 'recovery'):
                row[f'{name}: excess'] = result['position_excess_after_1s']
                row[f'{name}: p50_us'] = result['p50_us']
                row[f'{name}: p99_us'] = result['p99_us']
        rows.append(row)
    return rows


def weight_study(durations: Dict[str, float], gammas) -> list:
    rows = []
    for gamma in gammas:
        config = MpcConfig(weights=MpcWeights(smoothness=gamma))
        row = {'smoothness γ': gamma}
        for name in ('paper, mismatch', 'paper, noise'):
            result = closed_loop(Mpc(LIMITS, config), name, durations[name])
            row[f'{name}: rms'] = result['rms_after_1s']
            row[f'{name}: Δq̈_d rms'] = result['roughness']
        rows.append(row)
    return rows


def table(title: str, rows: list, columns: Optional[list] = None) -> None:
    columns = columns or list(rows[0])
    print_table(title, columns, [[row[c] for c in columns] for row in rows])


def run(quick: bool) -> dict:
    durations = ({'paper': 2.0, 'paper, mismatch': 2.0, 'paper, noise': 2.0, 'limits': 2.0,
                  'recovery': 1.5} if quick else
                 {'paper': 6.0, 'paper, mismatch': 6.0, 'paper, noise': 6.0, 'limits': 4.0,
                  'recovery': 2.0})
    results = {'durations_s': durations}
    metric_columns = ['p50_us', 'p99_us', 'max_us', 'iterations_p50', 'iterations_p99',
                      'unsolved', 'rms_after_1s', 'position_excess_after_1s']
    results['formulations'] = formulation_study(durations)
    table('Formulations, 7 joints, N = 20, eps 1e-5 unless defaults (solve µs per period, ADMM '
          'iterations summed over joints, unsolved share of joint-periods)', results['formulations'],
          ['formulation', 'workload'] + metric_columns)
    results['settings'] = settings_study(durations)
    table('OSQP settings and strategy, one change at a time from the defaults',
          results['settings'], ['variant', 'workload'] + metric_columns)
    results['overhead'] = overhead_study(500 if quick else 3000)
    table('Call overhead: 7 per-joint OSQP calls vs one stacked call (µs)', results['overhead'],
          ['calls', 'admm_iterations', 'p50_us', 'p99_us'])
    results['horizon'] = horizon_study(durations, (10, 20) if quick else (10, 15, 20, 30))
    table('Horizon study: tracking RMS after 1 s [rad], position excess beyond the bounds after '
          '1 s [rad], solve µs', results['horizon'])
    results['smoothness'] = weight_study(durations, (1e-8, 1e-6) if quick else (1e-9, 1e-8, 1e-7, 1e-6))
    table('Smoothness weight γ [s⁴/rad²]: tracking RMS after 1 s [rad] and RMS of the change of '
          'q̈_d between periods [rad/s²]', results['smoothness'])
    return results
