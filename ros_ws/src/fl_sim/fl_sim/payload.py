"""Optional payload rigidly attached to the arm's tip frame from a given time on.

A payload of mass m_p [kg], centre of mass c_p [m] in the tip (flange) frame and rotational inertia
I_p [kg m²] about its centre adds the spatial inertia  ᵗⁱᵖX_joint* (m_p, c_p, I_p)  to the body of the
last joint; the arm's M and η change accordingly (it is part of the mismatch ΔM, Δη the controller
has to learn). Off by default (``PlantConfig.payload = None``).
"""

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from fl_learning.robot_model import RobotModel
from fl_learning.validation import finite_vector
from fl_sim.true_model import density_second_moment

FLANGE_COM = (0.0, 0.0, 0.05)   # [m] the default payload's centre of mass in the flange frame
ATTACH_FRACTION = 0.6           # the experiment and the studies attach it at 60 % of a run


def attach_time(duration: float) -> float:
    """When a run of ``duration`` s attaches the payload [s] (ATTACH_FRACTION, to the ms)."""
    return round(ATTACH_FRACTION * duration, 3)


@dataclass(frozen=True)
class Payload:
    """A rigid payload at the tip frame: attached for every step with t_k ≥ ``attach_time`` [s]."""

    mass: float
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    attach_time: float = 0.0
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0.0):
            raise ValueError(f'payload mass must be > 0 kg, got {self.mass}')
        if not np.isfinite(self.attach_time):
            raise ValueError(f'attach_time must be finite, got {self.attach_time}')
        object.__setattr__(self, 'com', finite_vector('payload com', self.com, 3))
        inertia = np.asarray(self.inertia, dtype=float)
        if inertia.shape != (3, 3) or not np.isfinite(inertia).all() or not np.allclose(inertia, inertia.T):
            raise ValueError(f'payload inertia must be a finite symmetric 3x3 matrix, got {inertia}')
        if np.linalg.eigvalsh(density_second_moment(inertia)).min() < -1e-12:
            raise ValueError('payload inertia is not physically consistent (it violates the triangle '
                             'inequality or is not positive semi-definite)')
        object.__setattr__(self, 'inertia', inertia)


def with_payload(model: RobotModel, payload: Payload) -> RobotModel:
    """Copy of ``model`` carrying ``payload`` at its tip frame."""
    loaded = model.copy()
    frame = loaded.model.frames[loaded.model.getFrameId(loaded.tip_frame)]
    body = pin.Inertia(payload.mass, payload.com, payload.inertia)
    loaded.model.inertias[frame.parentJoint] = loaded.model.inertias[frame.parentJoint] + frame.placement.act(body)
    return loaded
