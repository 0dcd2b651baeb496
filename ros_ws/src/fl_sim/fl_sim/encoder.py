"""Joint encoder models: what the arm measures of its state, once per step.

Gaussian noise (``EncoderNoise``): the measured state is the true state plus seeded noise,

    q_meas = q + σ_q ν_q,    q̇_meas = q̇ + σ_q̇ ν_q̇,    ν ~ N(0, 1) i.i.d. per joint and reading

σ_q [rad], σ_q̇ [rad/s]. Off by default (``PlantConfig.encoder_noise = None``: exact readings). Note
that the Gramian estimate (q̇_{k+1} − q̇_k)/T carries velocity noise as √2 σ_q̇ / T.

Position-only measurement (``PositionEncoder``), as an arm like the iiwa measures: an absolute
encoder quantises the joint position to its resolution r [rad per count] (after any position
noise), and the driver estimates the velocity from successive readings, filtered first order
with time constant τ [s]::

    q_meas,k = r round(q_k / r),    d_k = (q_meas,k − q_meas,k−1) / T
    q̇_meas,k = q̇_meas,k−1 + a (d_k − q̇_meas,k−1),    a = T / (τ + T)

(τ = 0: the raw difference). The quantisation error is uniform within ±r/2 (σ = r/√12 per
reading); the difference carries it as up to r/T (2π/2²⁰ rad and 1 ms: 6 mrad/s), is the
velocity over the step before (half a step late), and the filter trades that noise for a lag of τ
more. Unlike Gaussian velocity noise, consecutive velocity readings share a position error, and
the Gramian estimate (q̇_{k+1} − q̇_k)/T sees the second difference of the quantisation error.
The first reading takes the true velocity (a driver whose estimate has settled before the run),
and a reading within the same step (the brakes engaging, q̇ = 0) takes the given velocity.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EncoderNoise:
    """Standard deviations of the position [rad] and velocity [rad/s] readings, ≥ 0."""

    position_std: float = 0.0
    velocity_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ('position_std', 'velocity_std'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value}')


@dataclass(frozen=True)
class PositionEncoder:
    """Position-only measurement (module docstring): ``resolution`` r > 0 [rad per count], the
    driver's velocity filter time constant ``velocity_filter`` τ ≥ 0 [s] (0: none)."""

    resolution: float
    velocity_filter: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.resolution) and self.resolution > 0.0):
            raise ValueError(f'resolution must be finite and > 0, got {self.resolution}')
        if not (np.isfinite(self.velocity_filter) and self.velocity_filter >= 0.0):
            raise ValueError(f'velocity_filter must be finite and >= 0, got '
                             f'{self.velocity_filter}')


class Encoder:
    """Reads states; draws from its own generator so the noise sequence depends only on the seed.

    :param position_only: measure positions only and estimate the velocities (None: q̇ measured).
    :param period: T [s] between readings (position-only measurement).
    """

    def __init__(self, noise: EncoderNoise | None, rng: np.random.Generator,
                 position_only: PositionEncoder | None = None, period: float = 1e-3) -> None:
        self.noise = noise
        self.position_only = position_only
        self.period = period
        self._rng = rng
        self._last: tuple[np.ndarray, np.ndarray] | None = None   # position-only: q, q̇ read

    def read(self, q: np.ndarray, qd: np.ndarray,
             advanced: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One reading of (q, q̇) (fresh copies; exact when there is no noise); ``advanced``: a
        step has passed since the last reading (False: the same step read again)."""
        noise = self.noise
        if noise is not None:
            q = q + noise.position_std * self._rng.standard_normal(q.shape)
            if self.position_only is None:
                qd = qd + noise.velocity_std * self._rng.standard_normal(qd.shape)
        if self.position_only is None:
            return q.copy(), qd.copy()
        resolution = self.position_only.resolution
        measured = resolution * np.round(q / resolution)
        if self._last is None or not advanced:
            velocity = qd.copy()
        else:
            last_q, last_qd = self._last
            gain = self.period / (self.position_only.velocity_filter + self.period)
            velocity = last_qd + gain * ((measured - last_q) / self.period - last_qd)
        self._last = (measured, velocity)
        return measured.copy(), velocity.copy()
