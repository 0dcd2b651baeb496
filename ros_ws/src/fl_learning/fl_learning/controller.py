"""The FL controller: τ_k = M̂(q_k) q̈_d,k + η̂(q_k, q̇_k) + f_k at every step (eqs. 10, 13).

Per step k, with the measured state x_k and the planned q̈_d,k::

    f_k = f(q_k, q̇_k, q̈_d,k)            the compensator's prediction, 0 while compensation is off
    τ_k = M̂(q_k) q̈_d,k + η̂(q_k, q̇_k) + f_k                                          (eq. 10)

With an ``effort_bound`` the controller never sends a torque that is not finite or beyond it:
a compensation that is not finite, or that takes τ beyond the bound, is dropped and the step
sends nominal FL (f = 0, eq. 6); if that too is beyond the bound (no bounded plan gives one), it
sends the nominal gravity torque ĝ(q) saturated at the effort limits. The step says why
(ControlStep.fallback).

The compensator is what the controller is given: the learner's newest model version
(fl_learning.learning.ModelVersion.model, a GP posterior mean: O(M) per step), or the simulator's
oracle (fl_sim.oracle). The controller learns nothing itself: learning runs beside the control
path (fl_learning.learning). The controller node and the in-process loop (fl_sim.closed_loop)
both drive this object.
"""

import time
from dataclasses import dataclass
from typing import Optional, Protocol, Tuple

import numpy as np

from fl_learning.feedback_linearization import FLTorque, fl_torque
from fl_learning.robot_model import RobotModel


class Compensator(Protocol):
    """The regressor f of eq. (13): a GP posterior mean (fl_learning.gp.PosteriorMean) is one."""

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """f(q, q̇, q̈), (n,) [N m]."""


@dataclass(frozen=True)
class ControlStep:
    """One computed command: torques [N m] and the prediction time [µs]."""

    torque: FLTorque
    compensation: np.ndarray
    predict_time_us: float
    fallback: str = ''   # why the law's torque was not sent (module docstring); '' when it was


class CompensatedFL:
    """The FL law of eq. (10) with the compensation of ``compensator`` (None: nominal FL, eq. 6).

    :param model: the a priori model M̂, η̂.
    :param effort_bound: the largest |τ_j| sent (n,) [N m] (module docstring); None: no check.
    """

    def __init__(self, model: RobotModel, compensator: Optional[Compensator] = None,
                 effort_bound: Optional[np.ndarray] = None) -> None:
        self.model = model
        self.compensator = compensator
        self.compensation = True   # add f (while there is a compensator)
        self.effort_bound = effort_bound

    def command(self, q: np.ndarray, qd: np.ndarray, qdd_desired: np.ndarray) -> ControlStep:
        """τ (eq. 10) at the measured state for the planned acceleration.

        :raises ValueError: on wrong shapes or non-finite inputs, or a compensation that is not
            n finite torques.
        """
        began = time.perf_counter()
        if self.compensation and self.compensator is not None:
            compensation = self.compensator.predict(q, qd, qdd_desired)
        else:
            compensation = np.zeros(self.model.n)
        predicted = time.perf_counter()
        torque, compensation, fallback = self._checked(q, qd, qdd_desired, compensation)
        return ControlStep(torque, compensation, (predicted - began) * 1e6, fallback)

    def _checked(self, q: np.ndarray, qd: np.ndarray, qdd_desired: np.ndarray,
                 compensation: np.ndarray) -> Tuple[FLTorque, np.ndarray, str]:
        """(τ to send, the f in it, why it is not the law's: '' when it is; module docstring)."""
        if self.effort_bound is None:
            return fl_torque(self.model, q, qd, qdd_desired, compensation), compensation, ''
        why = '' if np.isfinite(compensation).all() else 'non-finite compensation'
        if not why:
            torque = fl_torque(self.model, q, qd, qdd_desired, compensation)
            why = self._beyond(torque.tau)
            if not why:
                return torque, compensation, ''
            why += ' with the compensation'
        compensation = np.zeros(self.model.n)
        torque = fl_torque(self.model, q, qd, qdd_desired, compensation)
        beyond = self._beyond(torque.tau)
        if not beyond:
            return torque, compensation, f'{why}: sent without it'
        effort, zero = self.model.limits.effort, np.zeros_like(compensation)
        gravity = np.clip(self.model.inverse_dynamics(q, zero, zero), -effort, effort)
        return (FLTorque(gravity, gravity), compensation,
                f'{why}; {beyond} in nominal FL: sent the nominal gravity torque')

    def _beyond(self, tau: np.ndarray) -> str:
        """Which entry of ``tau`` exceeds the effort bound, '' if none."""
        outside = np.abs(tau) > self.effort_bound
        if not outside.any():
            return ''
        j = int(np.flatnonzero(outside)[0])
        return f'tau[{j}] = {tau[j]:.6g} N m beyond ±{self.effort_bound[j]:.6g}'
