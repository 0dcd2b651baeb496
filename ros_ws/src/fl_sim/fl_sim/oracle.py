"""The oracle compensation: f = the plant's true mismatch torque, the floor of any learned f.

With f(q, q̇, q̈_d) = (M − M̂) q̈_d + (η − η̂) + τ_f(q̇) from the simulator's own model
(:meth:`fl_sim.plant.Plant.mismatch_torque`), eq. (10) is exact FL at the start of every step:
q̈(t_k) = q̈_d,k. What tracking error remains comes from the rest of the loop (the torque held
over the step while q̇ and the friction change, the MPC, the encoder) and bounds what the GP can
reach. Only a simulation has it: it reads the plant, which no controller can.
"""

import numpy as np

from fl_sim.plant import Plant


class OracleCompensation:
    """A :class:`fl_learning.controller.Compensator` that knows the plant; learns nothing."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The true mismatch at the measured state for the planned q̈_d [N m]."""
        return self.plant.mismatch_torque(q, qd, qdd)

    def absorb(self, x: np.ndarray, y: np.ndarray) -> None:
        """Samples teach the oracle nothing."""

    def reset(self) -> None:
        """Nothing learned, nothing to forget."""
