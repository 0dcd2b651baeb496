"""The drive's safe hold command: what the realtime plant applies when no torque command is usable.

    τ_hold = ĝ(q) − M̂(q) q̇ / t_b,   ĝ(q) = τ̂(q, 0, 0)   (the nominal model's gravity torque)

saturated at the effort limits. It holds a resting arm against gravity as far as the nominal model
is right and brakes a moving one to rest: with M̂ ≈ M the arm decelerates as q̈ ≈ −q̇ / t_b, every
joint with the braking time t_b. Sampled at the period T (the command is held over the step), the
velocity then decays as q̇_{k+1} ≈ (1 − T / t_b) q̇_k, stable for T / t_b < 2 whatever the arm's
inertia, with room for a model error of tens of percent at t_b ≫ T. A joint damper τ = −D q̇
does not have that property: its sampled loop gain D T (M⁻¹)_jj exceeded 2 on the iiwa's wrist
at D = 5 N m s/rad (M_77 ≈ 0.004 kg m²), and the hold itself drove joint 7 to 4.5 rad/s in 9 ms
(found by the plant's safety monitor). What the nominal gravity misses, g − ĝ, is left: the
arm drifts at about t_b M⁻¹ (g − ĝ) (≈ 0.3 rad/s on one joint of the iiwa at 20 % error and
t_b = 0.05 s); the hold is meant for a few missing commands, the safety monitor for the rest.
It needs no command, reference or learned model.
Units: q [rad], q̇ [rad/s], t_b [s], τ [N m].
"""

import numpy as np

from fl_learning.robot_model import RobotModel


def hold_torque(model: RobotModel, q: np.ndarray, qd: np.ndarray, braking_time: float
                ) -> np.ndarray:
    """τ_hold (n,) [N m] at the measured (q, q̇), with ``model`` the nominal (a priori) arm.

    :raises ValueError: if ``braking_time`` is not > 0.
    """
    if not braking_time > 0.0:
        raise ValueError(f'braking_time must be > 0 s, got {braking_time}')
    qd = np.asarray(qd, dtype=float)
    gravity = model.inverse_dynamics(q, np.zeros_like(qd), np.zeros_like(qd))
    effort = model.limits.effort
    return np.clip(gravity - model.mass_matrix(q) @ qd / braking_time, -effort, effort)
