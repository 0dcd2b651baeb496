"""When an MPC plan applies: the pipelined convention, fallback and status.

Convention (pipelined, one period ahead). At t_j the MPC receives the measured state x_j. The
input over [t_j, t_j + T) was committed one period earlier (ZOH, eq. 15), so the state at
t_j + T is known exactly under the prediction model::

    x̂_{j+1} = Φ x_j + Γ u_committed                                  (eq. 17)

The plan is computed from x̂_{j+1}, with u_{-1} = u_committed in the smoothness term, and its
first input is applied over [t_j + T, t_j + 2T). The solve thus has a whole period of time
budget and the 1 kHz loop never waits for it; the command for every period is fixed one period in
advance, so a lockstep run is deterministic whatever the solve time. The cost is one period of
delay in reacting to a disturbance, which the forward prediction removes exactly when the model
holds (the perfectly linearised arm) and approximately otherwise. Before the first plan the
committed input is zero.

A plan is a function of time: row i holds over [t_j + (i+1)T, t_j + (i+2)T), and a controller
without a newer plan (realtime: the MPC late) goes on with its next rows. A call m periods after
the previous one (realtime: ticks skipped) therefore takes the previous plan's row m − 1 as the
committed input (zero past its end), and falls back to that plan advanced m periods.

The reference is sampled at the predicted steps t_j + T + iT, i = 1 … N.

Failure handling, per joint (the joints' QPs are independent):

* solved (a KKT-certified optimum, or OSQP ``solved``; see ``fl_mpc.mpc``) → the new plan,
  status SOLVED;
* not solved within the iteration budget or the time budget (realtime), or a numerical
  failure → the previous plan advanced
  to this call (one period), padded with zero acceleration, status FALLBACK; consecutive
  fallbacks keep advancing it, for as many periods as it has steps left;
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

    valid_from: float          # t_j + T [s]
    qdd: np.ndarray            # (n,) q̈_d [rad/s²]
    status: PlanStatus         # worst over the joints
    joint_status: np.ndarray   # (n,) PlanStatus values per joint
    iterations: int            # ADMM iterations, summed over the joints
    solve_time_us: float       # wall clock of the MPC solve [µs]
    plan: np.ndarray           # (N, n) q̈_d over the horizon; row 0 is ``qdd``


class PipelinedPlanner:
    """Plans with ``mpc`` one period ahead of the measured state (see the module docstring).

    :param mpc: the controller (its period is the planning period T).
    :param reference_preview: ``times (N,) -> (q_d (N, n), q̇_d (N, n))``, e.g.
        ``SinusoidalReference(...).preview``; or None to pass one to every ``plan`` call.
    """

    def __init__(self, mpc: Mpc, reference_preview: Optional[ReferencePreview] = None) -> None:
        self.mpc, self.reference_preview = mpc, reference_preview
        self._steps = mpc.period * np.arange(1, mpc.horizon + 1)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: no plan, zero committed input, cold MPC."""
        n = self.mpc.n_joints
        self._plan = np.zeros((self.mpc.horizon, n))   # zero past each joint's valid rows
        self._plan_left = np.zeros(n, dtype=int)  # valid steps of _plan per joint
        self._last_time = None
        self.mpc.reset()

    def plan(self, t_j: float, q_j: np.ndarray, qd_j: np.ndarray,
             reference_preview: Optional[ReferencePreview] = None,
             deadline_ns: Optional[int] = None) -> PlanCommand:
        """The command for [t_j + T, t_j + 2T) from the state (q_j, q̇_j) measured at t_j [s].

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
        elapsed = 1 if self._last_time is None else max(1, round((t_j - self._last_time)
                                                                / self.mpc.period))
        # The previous plan started `elapsed` periods ago: advance it as far, zero past its end.
        horizon, n = self._plan.shape
        shifted = np.vstack([self._plan[elapsed:], np.zeros((min(elapsed, horizon), n))])
        left = np.maximum(self._plan_left - elapsed, 0)
        committed = self._plan[elapsed - 1] if elapsed <= horizon else np.zeros(n)
        q_next, qd_next = step(q_j, qd_j, committed, self.mpc.period)
        preview = self.reference_preview if reference_preview is None else reference_preview
        q_ref, qd_ref = self._reference(preview, t_j + self.mpc.period + self._steps)
        solution = self.mpc.solve(q_next, qd_next, committed, q_ref, qd_ref, deadline_ns)

        fallback = ~solution.solved & (left > 0)
        failed = ~solution.solved & (left == 0)
        plan = np.where(solution.solved, solution.qdd, np.where(fallback, shifted, 0.0))
        plan = self.mpc.limits.clip_acceleration(plan)
        if not np.isfinite(plan).all():
            raise RuntimeError(f'MPC produced a non-finite plan: {plan}')  # unreachable by design

        joint_status = np.full(self.mpc.n_joints, PlanStatus.SOLVED, dtype=int)
        joint_status[fallback], joint_status[failed] = PlanStatus.FALLBACK, PlanStatus.FAILED
        self._plan = plan
        self._plan_left = np.where(solution.solved, self.mpc.horizon, np.where(fallback, left, 0))
        self._last_time = t_j
        return PlanCommand(t_j + self.mpc.period, plan[0].copy(), PlanStatus(joint_status.max()),
                           joint_status, int(solution.iterations.sum()), solution.solve_time_us,
                           plan.copy())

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
