"""The drive's safety monitor: when the arm must be braked, whatever the controller commands.

Like the safety controller of an industrial arm (KUKA's joint velocity and position monitoring), it
watches the true joint state after every step and trips once

* a joint reached its position limit: it ran into the plant's hard stop (fl_sim.plant), moving
  outwards, q_j = q_min,j or q_max,j;
* a joint moved faster than its velocity limit allows: |q̇_j| > ``velocity_factor`` · q̇_max,j
  (none where the URDF gives no velocity limit);
* the drive saturated a torque for ``saturation_time`` without a break: |τ_cmd,j| > τ_max,j on
  some joint at every step of it (the controller asks for what the arm cannot give).

A trip is final until :meth:`SafetyMonitor.reset`: the plant brakes the arm and holds it at rest
(fl_sim.plant.Plant.brake) and refuses torque commands. Units: rad, rad/s, s.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from fl_learning.input_bounds import given
from fl_learning.robot_model import JointLimits


@dataclass(frozen=True)
class SafetySettings:
    """Thresholds of the monitor (module docstring).

    :param velocity_factor: trip above this multiple of each joint's velocity limit (> 0).
    :param saturation_time: trip after this long of saturated torque, every step [s] (> 0).
    """

    velocity_factor: float = 1.0
    saturation_time: float = 0.5

    def __post_init__(self) -> None:
        if not (np.isfinite(self.velocity_factor) and self.velocity_factor > 0.0):
            raise ValueError(f'velocity_factor must be > 0, got {self.velocity_factor}')
        if not (np.isfinite(self.saturation_time) and self.saturation_time > 0.0):
            raise ValueError(f'saturation_time must be > 0 s, got {self.saturation_time}')


class SafetyMonitor:
    """Trips on the first violation of the module docstring's rules and keeps the reason."""

    def __init__(self, limits: JointLimits, names: Sequence[str], period: float,
                 settings: SafetySettings = SafetySettings()) -> None:
        """:param period: the plant's step T [s]; the saturation time is counted in steps of it."""
        self.names = list(names)
        self.limits = limits
        self.settings = settings
        self.velocity_bound = settings.velocity_factor * given(limits.velocity)
        self.saturation_steps = max(1, int(np.ceil(settings.saturation_time / period - 1e-9)))
        self.saturated_for = 0   # steps in a row with a saturated torque
        self.reason: Optional[str] = None

    @property
    def tripped(self) -> bool:
        return self.reason is not None

    def check(self, t: float, q: np.ndarray, qd: np.ndarray, at_stop: np.ndarray,
              saturated: np.ndarray) -> Optional[str]:
        """The reason to stop after the step that reached (q, q̇) at time ``t`` [s], None if
        there is none; ``at_stop`` and ``saturated`` are that step's per-joint masks."""
        if self.tripped:
            return self.reason
        self.saturated_for = self.saturated_for + 1 if np.any(saturated) else 0
        reason = None
        if np.any(at_stop):
            j = int(np.flatnonzero(at_stop)[0])
            reason = (f'{self.names[j]} reached its position limit at q = {q[j]:.4f} rad '
                      f'(limits [{self.limits.position_lower[j]:.4f}, '
                      f'{self.limits.position_upper[j]:.4f}])')
        elif np.any(np.abs(qd) > self.velocity_bound):
            j = int(np.argmax(np.abs(qd) / self.velocity_bound))
            reason = (f'{self.names[j]} at {qd[j]:.3f} rad/s, beyond '
                      f'{self.settings.velocity_factor:g} x its velocity limit '
                      f'{self.limits.velocity[j]:.3f} rad/s')
        elif self.saturated_for >= self.saturation_steps:
            joints = [self.names[j] for j in np.flatnonzero(saturated)]
            reason = (f'torque saturated for {self.settings.saturation_time:g} s without a break '
                      f'(now on {joints})')
        if reason is not None:
            self.reason = f'safety stop at t = {t:.3f} s: {reason}'
        return self.reason

    def reset(self) -> None:
        """Clear a trip (the plant releases its brakes)."""
        self.reason = None
        self.saturated_for = 0
