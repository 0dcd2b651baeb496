"""One step of the arm as its drive reports it: what a learning sample is made of (no ROS).

A learning sample (eq. 12) needs, for the step [t_k, t_{k+1}): the measured states x_k and x_{k+1},
and the q̈_d,k and f_k of the command the drive really applied over that step, which in realtime
may be an older one (the drive holds the last command it received). The plant reports all of it
per step (``AppliedCommand``, in batches beside the loop), so a transition needs no pairing of
topics by stamp and the dataset node needs no per-step message. All stamps are integer
nanoseconds.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

HOLD = 'hold command (no controller command applied)'
SATURATED = 'torque saturated over the step'
MISSING = 'missing steps (no report of what the drive did)'   # a report lost on the way


@dataclass(frozen=True)
class State:
    """Measured state at ``stamp`` [ns]: q [rad], q̇ [rad/s]."""

    stamp: int
    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True, eq=False)
class Applied:
    """What the drive did over the step starting at ``stamp``: the command it applied
    (``command_stamp`` None: the hold command, whose q̈_d and f are zeros), the states it
    measured at the step's start and end, and the torque it applied."""

    stamp: int
    command_stamp: Optional[int]
    saturated: bool
    q: np.ndarray              # q_k [rad]
    qd: np.ndarray             # q̇_k [rad/s]
    q_next: np.ndarray         # q_{k+1} [rad]
    qd_next: np.ndarray        # q̇_{k+1} [rad/s]
    qdd_desired: np.ndarray    # the command's q̈_d [rad/s²]
    compensation: np.ndarray   # its f [N m]
    effort: np.ndarray         # τ applied [N m]

    @property
    def fresh(self) -> bool:
        """The command applied answers the step's own state."""
        return self.command_stamp == self.stamp

    @property
    def stale(self) -> bool:
        """The command applied answers an older state than the step's start (realtime: the
        drive held it): its q̈_d and f were computed for that state, not for x_k."""
        return self.command_stamp is not None and self.command_stamp != self.stamp

    @property
    def unusable_reason(self) -> Optional[str]:
        """Why the step's sample would not be the mismatch (None: it would)."""
        if self.command_stamp is None:
            return HOLD
        return SATURATED if self.saturated else None
