"""Physical bounds of what the loop's messages may carry, from the arm's limits.

A message can be finite and still absurd (a state at 1e200 rad overflows the Gramian; an
acceleration command of 1e200 rad/s² gives a NaN torque). fl_learning.wire rejects every field
outside these bounds before a node uses it:

* positions q ∈ [q_min − m, q_max + m], m = ``POSITION_MARGIN`` (the plant's hard stops keep the
  true q inside the limits; the margin covers encoder noise and a robot's own overtravel);
* velocities |q̇_j| ≤ ``VELOCITY_FACTOR`` · q̇_max,j;
* accelerations |q̈_j| ≤ 2 · ``VELOCITY_FACTOR`` · q̇_max,j / ``SHORTEST_PERIOD``: the most two
  bounded velocities can differ over one period at the plant's highest rate (the URDF has no
  acceleration limits; a Gramian estimate is such a difference over the period);
* torques (commands, compensation, learning targets) |τ_j| ≤ ``EFFORT_FACTOR`` · τ_max,j (the
  plant saturates commands at τ_max and says so; beyond the factor a command is not a torque
  any controller meant).

A limit the URDF leaves at 0 (none given) bounds nothing.

Units: rad, rad/s, rad/s², N m, s.
"""

from dataclasses import dataclass

import numpy as np

from fl_learning.robot_model import JointLimits

POSITION_MARGIN = 0.1    # rad
VELOCITY_FACTOR = 10.0
EFFORT_FACTOR = 10.0
SHORTEST_PERIOD = 1e-4   # s: the plant's highest rate is 10 kHz


@dataclass(frozen=True)
class InputBounds:
    """Per-joint bounds (n,) of the module docstring."""

    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray

    @classmethod
    def from_limits(cls, limits: JointLimits) -> 'InputBounds':
        velocity = VELOCITY_FACTOR * given(limits.velocity)
        return cls(position_lower=limits.position_lower - POSITION_MARGIN,
                   position_upper=limits.position_upper + POSITION_MARGIN, velocity=velocity,
                   acceleration=2.0 * velocity / SHORTEST_PERIOD,
                   effort=EFFORT_FACTOR * given(limits.effort))


def given(limit: np.ndarray) -> np.ndarray:
    """``limit`` where the URDF gives one (> 0), +inf where it leaves 0."""
    return np.where(limit > 0.0, limit, np.inf)
