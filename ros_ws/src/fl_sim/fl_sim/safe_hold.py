"""The drive's safe hold command, which the realtime plant applies when no torque command is usable.

    τ_hold = ĝ(q) − D q̇,   ĝ(q) = τ̂(q, 0, 0)   (the nominal model's gravity torque)

saturated at the effort limits. It holds a resting arm against gravity as far as the nominal model
is right and brakes a moving one with the joint damping D; it needs no command, reference or
learned model. Units: q [rad], q̇ [rad/s], D [N m s/rad], τ [N m].
"""

import numpy as np

from fl_learning.robot_model import RobotModel


def hold_torque(model: RobotModel, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
    """τ_hold (n,) [N m] at the measured (q, q̇), with ``model`` the nominal (a priori) arm."""
    gravity = model.inverse_dynamics(q, np.zeros_like(q), np.zeros_like(q))
    effort = model.limits.effort
    return np.clip(gravity - damping * np.asarray(qd, dtype=float), -effort, effort)
