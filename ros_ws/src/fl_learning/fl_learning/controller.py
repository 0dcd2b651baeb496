"""The FL controller: τ_k = M̂(q_k) q̈_d,k + η̂(q_k, q̇_k) + f_k at every step (eqs. 10, 13).

Per step k, with the measured state x_k and the planned q̈_d,k::

    f_k = f(q_k, q̇_k, q̈_d,k)            the compensator's prediction, 0 while compensation is off
    τ_k = M̂(q_k) q̈_d,k + η̂(q_k, q̇_k) + f_k                                          (eq. 10)

The compensator is what the controller is given: the learner's newest model version
(fl_learning.learning.ModelVersion.model, a GP posterior mean: O(M) per step), or the simulator's
oracle (fl_sim.oracle). The controller learns nothing itself: learning runs beside the control
path (fl_learning.learning). The controller node and the in-process loop (fl_sim.closed_loop)
both drive this object.
"""

import time
from dataclasses import dataclass
from typing import Optional, Protocol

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


class CompensatedFL:
    """The FL law of eq. (10) with the compensation of ``compensator`` (None: nominal FL, eq. 6).

    :param model: the a priori model M̂, η̂.
    """

    def __init__(self, model: RobotModel, compensator: Optional[Compensator] = None) -> None:
        self.model = model
        self.compensator = compensator
        self.compensation = True   # add f (while there is a compensator)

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
        return ControlStep(fl_torque(self.model, q, qd, qdd_desired, compensation), compensation,
                           (predicted - began) * 1e6)
