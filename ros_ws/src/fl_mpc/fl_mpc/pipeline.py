"""When an MPC plan applies: the pipelined convention, fallback and status.

Convention (pipelined, ``lead`` periods L ahead; L = 1 by default). At t_j the MPC receives the
measured state x_j. The inputs over [t_j, t_j + L T) were committed by the earlier plans (ZOH,
eq. 15), so the state at t_j + L T is known exactly under the prediction model::

    x̂_{j+1} = Φ x_j + Γ u_committed          (eq. 17; L = 1, and applied L times for L > 1)

The plan is computed from it, with u_{-1} = the last committed input in the smoothness term, and
its first input is applied over [t_j + L T, t_j + (L+1) T). The solve thus has L whole periods of
time budget and the 1 kHz loop never waits for it; the command for every period is fixed in
advance, so a lockstep run is deterministic whatever the solve time. The cost is L periods of
delay in reacting to a disturbance, which the forward prediction removes exactly when the model
holds (the perfectly linearised arm) and approximately otherwise. Before the first plan the
committed input is zero. In realtime the plan also has to reach the controller: with L = 2 it
has a period more to do so before its first period begins (the mpc node's realtime default).

A plan is a function of time: row i holds over [t_j + (L+i)T, t_j + (L+i+1)T), and a controller
without a newer plan (realtime: the MPC late) goes on with its next rows. The planner keeps that
timeline of committed rows: a call m periods after the previous one (realtime: ticks skipped)
takes the rows it holds for [t_j, t_j + L T) as committed (zero past its end), and falls back to
it advanced as far.

The reference is sampled at the predicted steps t_j + L T + iT, i = 1 … N.

Failure handling, per joint (the joints' QPs are independent):

* solved (a KKT-certified optimum, or OSQP ``solved``; see ``fl_mpc.mpc``) → the new plan,
  status SOLVED;
* not solved within the iteration budget or the time budget (realtime), or a numerical
  failure → the previous plan advanced to this call's first period, padded with zero
  acceleration, status FALLBACK; consecutive fallbacks keep advancing it, for as many periods
  as it has steps left;
* no previous plan left → zero acceleration, status FAILED.

The command's status is the worst over the joints. Every command is finite and within the hard
bounds (clipped, then checked). Outputs are a deterministic function of the call sequence:
identical calls give bit-identical commands; only ``solve_time_us`` (wall clock) differs.

Status codes equal fl_msgs/AccelerationCommand's STATUS_* constants.
"""

from dataclasses import dataclass
from enum import IntEnum
from typing import Callable, Optional, Tuple

import numpy as np
from fl_learning.double_integrator import step

from fl_mpc.mpc import Mpc

ReferencePreview = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]]


class PlanStatus(IntEnum):
    """fl_msgs/AccelerationCommand STATUS_* values."""

    SOLVED = 0
    FALLBACK = 1
    FAILED = 2
    INITIAL = 3  # the committed input before the first plan (zero); published by the node


@dataclass(frozen=True)
class PlanCommand:
    """What the MPC commands at one call: ``qdd`` holds over [valid_from, valid_from + T)."""

    valid_from: float          # t_j + L T [s]
    qdd: np.ndarray            # (n,) q̈_d [rad/s²]
    status: PlanStatus         # worst over the joints
    joint_status: np.ndarray   # (n,) PlanStatus values per joint
    iterations: int            # ADMM iterations, summed over the joints
    solve_time_us: float       # wall clock of the MPC solve [µs]
    plan: np.ndarray           # (N, n) q̈_d over the horizon; row 0 is ``qdd``


class PipelinedPlanner:
    """Plans with ``mpc`` ``lead`` periods ahead of the measured state (the module docstring).

    :param mpc: the controller (its period is the planning period T).
    :param reference_preview: ``times (N,) -> (q_d (N, n), q̇_d (N, n))``, e.g.
        ``SinusoidalReference(...).preview``; or None to pass one to every ``plan`` call.
    :param lead: L ≥ 1, periods from the state a plan is computed from to its first period.
    :raises ValueError: on a lead < 1.
    """

    def __init__(self, mpc: Mpc, reference_preview: Optional[ReferencePreview] = None,
                 lead: int = 1) -> None:
        if lead < 1:
            raise ValueError(f'lead must be >= 1 period, got {lead}')
        self.mpc, self.reference_preview, self.lead = mpc, reference_preview, lead
        self._steps = mpc.period * np.arange(1, mpc.horizon + 1)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: no plan, zero committed input, cold MPC."""
        n = self.mpc.n_joints
        # the committed rows from the last call's t_j on (the lead's, then the plan's), zero past
        # each joint's valid ones
        self._timeline = np.zeros((self.lead + self.mpc.horizon, n))
        self._timeline_left = np.zeros(n, dtype=int)
        self._last_time = None
        self.mpc.reset()

    def plan(self, t_j: float, q_j: np.ndarray, qd_j: np.ndarray,
             reference_preview: Optional[ReferencePreview] = None,
             deadline_ns: Optional[int] = None) -> PlanCommand:
        """The command for [t_j + L T, t_j + (L+1) T) from the state (q_j, q̇_j) measured at
        t_j [s].

        Called once per period T (t_j increasing) or, skipping ticks, m periods after the
        previous call (t_j rounded to whole periods; see the module docstring).

        :param reference_preview: the reference for this call (e.g. the window a reference node
            sent for t_j); default the planner's own.
        :param deadline_ns: the solve's wall-clock deadline (``Mpc.solve``; None: none): the
            joints not solved by then fall back as if out of iterations.
        :raises ValueError: on a non-finite or non-increasing t_j, a state of the wrong shape or
            not finite, no reference, or a preview of the wrong shape; the planner is unchanged.
        """
        self._check_time(t_j)
        q_j, qd_j = self._state(q_j, qd_j)
        lead, horizon, n = self.lead, self.mpc.horizon, self.mpc.n_joints
        elapsed = 0 if self._last_time is None else max(1, round((t_j - self._last_time)
                                                                / self.mpc.period))
        # The timeline from t_j on: the committed rows of the lead, then the previous plan
        # advanced to this one's first period (the fallback), zero past their ends.
        ahead = np.vstack([self._timeline[elapsed:], np.zeros((elapsed, n))])
        committed, shifted = ahead[:lead], ahead[lead:lead + horizon]
        left = np.maximum(self._timeline_left - elapsed - lead, 0)
        q_next, qd_next = q_j, qd_j
        for row in committed:
            q_next, qd_next = step(q_next, qd_next, row, self.mpc.period)
        preview = self.reference_preview if reference_preview is None else reference_preview
        q_ref, qd_ref = self._reference(preview, t_j + lead * self.mpc.period + self._steps)
        solution = self.mpc.solve(q_next, qd_next, committed[-1], q_ref, qd_ref, deadline_ns)

        fallback = ~solution.solved & (left > 0)
        failed = ~solution.solved & (left == 0)
        plan = np.where(solution.solved, solution.qdd, np.where(fallback, shifted, 0.0))
        plan = self.mpc.limits.clip_acceleration(plan)
        if not np.isfinite(plan).all():
            raise RuntimeError(f'MPC produced a non-finite plan: {plan}')  # unreachable by design

        joint_status = np.full(self.mpc.n_joints, PlanStatus.SOLVED, dtype=int)
        joint_status[fallback], joint_status[failed] = PlanStatus.FALLBACK, PlanStatus.FAILED
        self._timeline = np.vstack([committed, plan])
        self._timeline_left = lead + np.where(solution.solved, horizon,
                                              np.where(fallback, left, 0))
        self._last_time = t_j
        return PlanCommand(t_j + lead * self.mpc.period, plan[0].copy(),
                           PlanStatus(joint_status.max()), joint_status,
                           int(solution.iterations.sum()), solution.solve_time_us, plan.copy())

    @property
    def committed(self) -> np.ndarray:
        """The rows committed at the last call for its lead, [t_j, t_j + L T) ((L, n); zero before
        the first plan)."""
        return self._timeline[:self.lead].copy()

    def _check_time(self, t_j: float) -> None:
        if not np.isfinite(t_j):
            raise ValueError(f't_j must be finite, got {t_j}')
        if self._last_time is not None and not t_j > self._last_time:
            raise ValueError(f't_j must increase: {t_j} after {self._last_time}')

    def _state(self, q_j, qd_j) -> Tuple[np.ndarray, np.ndarray]:
        n = self.mpc.n_joints
        out = []
        for name, value in (('q_j', q_j), ('qd_j', qd_j)):
            array = np.asarray(value, dtype=float)
            if array.shape != (n,) or not np.isfinite(array).all():
                raise ValueError(f'{name} must be a finite array of shape ({n},), got {value!r}')
            out.append(array)
        return out[0], out[1]

    def _reference(self, preview: Optional[ReferencePreview],
                   times: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        if preview is None:
            raise ValueError('no reference preview: pass one to the planner or to plan()')
        q_ref, qd_ref = preview(times)
        shape = (self.mpc.horizon, self.mpc.n_joints)
        q_ref, qd_ref = np.asarray(q_ref, dtype=float), np.asarray(qd_ref, dtype=float)
        if q_ref.shape != shape or qd_ref.shape != shape:
            raise ValueError(f'reference preview must return two arrays of shape {shape}, '
                             f'got {q_ref.shape} and {qd_ref.shape}')
        return q_ref, qd_ref
