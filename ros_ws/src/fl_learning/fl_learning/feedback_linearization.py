"""Feedback-linearization torque with a learned compensation, and its learning target (eqs. 6, 10–12).

Nominal FL (eq. 6) and compensated FL (eq. 10), at step k with the state measured at t_k::

    τ̂_FL,k = M̂(q_k) q̈_d,k + η̂(q_k, q̇_k)
    τ_FL,k = τ̂_FL,k + f_k,              f_k = f(q_k, q̇_k, q̈_d,k)  (eq. 13, the regressor's prediction)

Applied to the real arm M q̈ + η + τ_f = τ (eqs. 1, 4, 5) it gives, with ΔM = M − M̂, Δη = η − η̂,

    M̂ (q̈_d,k − q̈_k) + f_k = ΔM q̈_k + Δη + τ_f                                      (eq. 11)

so once the acceleration q̈_g,k the arm really had is reconstructed (:mod:`fl_learning.gramian`), the
sample X_k = (q_k, q̇_k, q̈_g,k) with target

    Y_k = M̂(q_k) (q̈_d,k − q̈_g,k) + f_k                                              (eq. 12)

is the unmodelled torque ΔM q̈ + Δη + τ_f at that state — computed without any torque measurement.
A regressor trained on (X, Y) and queried at (q, q̇, q̈_d) predicts the torque that makes the arm
follow q̈_d: with f = ΔM q̈_d + Δη + τ_f exactly, eq. (11) gives M(q̈_d − q̈) = 0, i.e. q̈ = q̈_d.

Caveat: Y_k uses the commanded f_k and τ. If the drive saturated τ over the step, the sample is not the
unmodelled torque (the simulator reports saturation; real drives report it too).

Units: q [rad], q̇ [rad/s], q̈ [rad/s²], torques [N m].
"""

from dataclasses import dataclass

import numpy as np

from fl_learning.robot_model import RobotModel
from fl_learning.validation import finite_vector


@dataclass(frozen=True)
class FLTorque:
    """Torques of one FL step [N m]: ``tau`` = τ_FL (eq. 10), ``tau_nominal`` = τ̂_FL (eq. 6)."""

    tau: np.ndarray
    tau_nominal: np.ndarray


def fl_torque(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd_desired: np.ndarray,
              compensation: np.ndarray) -> FLTorque:
    """τ = M̂(q) q̈_d + η̂(q, q̇) + f (eq. 10); the nominal part is one RNEA pass of the model.

    :param model: the a priori model M̂, η̂.
    :param compensation: f, the regressor's torque prediction (n,) [N m]; zeros for plain FL (eq. 6).
    :raises ValueError: on wrong shapes or non-finite inputs.
    """
    tau_nominal = model.inverse_dynamics(q, qd, qdd_desired)
    return FLTorque(tau=tau_nominal + finite_vector('compensation', compensation, model.n),
                    tau_nominal=tau_nominal)


def learning_target(model: RobotModel, q: np.ndarray, qdd_desired: np.ndarray, qdd_gramian: np.ndarray,
                    compensation: np.ndarray) -> np.ndarray:
    """Y = M̂(q) (q̈_d − q̈_g) + f (eq. 12), the unmodelled torque at the sample's state [N m].

    :param qdd_desired: q̈_d,k commanded over the step (n,) [rad/s²].
    :param qdd_gramian: q̈_g,k reconstructed from x_k, x_{k+1} (n,) [rad/s²].
    :param compensation: f_k applied over the step (n,) [N m].
    :raises ValueError: on wrong shapes or non-finite inputs.
    """
    difference = (finite_vector('qdd_desired', qdd_desired, model.n)
                  - finite_vector('qdd_gramian', qdd_gramian, model.n))
    return model.mass_matrix(q) @ difference + finite_vector('compensation', compensation, model.n)
