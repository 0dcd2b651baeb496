"""The GP's inputs φ(x) for X = (q, q̇, q̈): scaled, plus friction features (LearnerConfig).

    φ(x) = (x / s_x, tanh(q̇ / w))   if w > 0,    φ(x) = x / s_x   if w = 0

with the normalisation's input scales s_x (3n,) and the width w [rad/s] of the velocity features
(:class:`~fl_learning.gp.LearnerConfig` ``velocity_feature_width``: a kernel on X warped by them,
still a function of X). The learner and every evaluation of its posterior mean use this one map,
so that the controller's compensation equals the learner's prediction to the bit.
"""

from dataclasses import dataclass

import numpy as np

from .normalization import Normalization


@dataclass(frozen=True)
class InputFeatures:
    """φ of the module docstring for n joints (inputs R^{3n}).

    :param normalization: s_x (3n,) and s_y (n,).
    :param velocity_feature_width: w [rad/s] ≥ 0; 0: no friction features.
    """

    normalization: Normalization
    velocity_feature_width: float = 0.0

    def __post_init__(self) -> None:
        width = self.velocity_feature_width
        if not (np.isfinite(width) and width >= 0.0):
            raise ValueError(f'velocity_feature_width must be >= 0 rad/s (0: off), got {width}')
        if self.normalization.dim != 3 * self.normalization.n_out:
            raise ValueError(f'inputs must be (q, q̇, q̈) of the {self.normalization.n_out} joints: '
                             f'{3 * self.normalization.n_out} scales, got {self.normalization.dim}')

    @property
    def n_joints(self) -> int:
        return self.normalization.n_out

    @property
    def dim(self) -> int:
        """Dimension of φ(x): 3n, or 4n with the friction features."""
        return (4 if self.velocity_feature_width else 3) * self.n_joints

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """φ(x) for one input (3n,) or a batch (N, 3n)."""
        scaled = self.normalization.inputs(x)
        width = self.velocity_feature_width
        if not width:
            return scaled
        n = self.n_joints
        return np.concatenate([scaled, np.tanh(x[..., n:2 * n] * (1.0 / width))], axis=-1)
