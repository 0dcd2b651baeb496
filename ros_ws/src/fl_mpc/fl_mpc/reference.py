"""Reference trajectories in joint space: the paper's task and time-stamped waypoints.

Both give the desired q_d, q̇_d, q̈_d at any time t [s] (``sample``), and q_d, q̇_d at the MPC's
predicted steps (``preview``, what ``fl_mpc.pipeline.PipelinedPlanner`` takes).

``SinusoidalReference`` — the paper's task (section 5): joints 1-6 follow sinusoids, joint 7 stays
at rest. Each joint starts at rest at its initial configuration q₀::

    q_d(t) = q₀ + A (1 - cos ωt),   q̇_d(t) = A ω sin ωt,   q̈_d(t) = A ω² cos ωt     (t ≥ 0)

so q_d(0) = q₀, q̇_d(0) = 0; the motion spans [q₀, q₀ + 2A] with peak speed |A| ω and peak
acceleration |A| ω². Before t = 0 it holds q₀ at rest.

``TrajectoryReference`` — waypoints (times, positions, optional velocities), what a
trajectory_msgs/JointTrajectory carries, joined by piecewise-cubic Hermite interpolation: on
[t_k, t_{k+1}] the cubic matching q and q̇ at both ends (C¹, exact for any cubic). Without
velocities, the velocities are those of the C² cubic spline through the positions that starts and
ends at rest (clamped). Before the first and after the last waypoint the reference holds that
waypoint at rest.
"""

from dataclasses import dataclass
from typing import Optional, Protocol, Tuple

import numpy as np

DEG = np.pi / 180.0


class Reference(Protocol):
    """What the MPC layer needs from a reference."""

    n_joints: int

    def sample(self, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at time t [s], (n,) each."""

    def preview(self, times: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """q_d, q̇_d at the given times (N,) [s], (N, n) each."""


# KUKA LBR iiwa 7 R800 data-sheet limits the paper task is chosen against (the robot model's URDF
# carries the same; pass those to ``check_within`` in a running system).
IIWA7_POSITION_LIMIT_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0)
IIWA7_VELOCITY_LIMIT_DEG_S = (98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0)

# The paper's task on the iiwa 7: every joint sweeps at most 30 % of its position range, stays
# ≥ 30° from its limits and peaks at ≤ 61 % of its velocity limit (joint 5: 84.8 of 140 °/s);
# peak accelerations ≤ 2.8 rad/s² (joint 5). test_reference_sinusoid.py checks these figures.
PAPER_TASK_CENTER_DEG = (0.0, 35.0, 0.0, -60.0, 0.0, 30.0, 0.0)
PAPER_TASK_AMPLITUDE_DEG = (40.0, 25.0, 40.0, 30.0, 45.0, 35.0, 0.0)
PAPER_TASK_FREQUENCY_HZ = (0.20, 0.25, 0.20, 0.25, 0.30, 0.30, 0.0)


def _as_times(times: np.ndarray) -> np.ndarray:
    array = np.asarray(times, dtype=float)
    if array.ndim != 1 or not np.isfinite(array).all():
        raise ValueError(f'times must be a finite 1-D array, got {times!r}')
    return array


def _as_time(t: float) -> float:
    try:
        value = float(t)
    except (TypeError, ValueError):
        value = np.nan
    if np.ndim(t) != 0 or not np.isfinite(value):
        raise ValueError(f't must be a finite scalar [s], got {t!r}')
    return value


@dataclass(frozen=True)
class SinusoidalReference:
    """q_d(t) = q₀ + A (1 - cos 2πf t) per joint (see the module docstring).

    :param initial: q₀, the configuration at t = 0 [rad], (n,).
    :param amplitude: A [rad], (n,) (sign sets the direction; 0 keeps the joint at rest).
    :param frequency: f [Hz], (n,), ≥ 0.
    """

    initial: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray

    def __post_init__(self) -> None:
        arrays = {}
        for name in ('initial', 'amplitude', 'frequency'):
            array = np.array(getattr(self, name), dtype=float)
            if array.ndim != 1 or array.size == 0 or not np.isfinite(array).all():
                raise ValueError(f'{name} must be a finite non-empty 1-D array, got {array!r}')
            arrays[name] = array
        if len({a.size for a in arrays.values()}) != 1:
            raise ValueError('initial, amplitude and frequency must have one entry per joint, got '
                             f'sizes {[a.size for a in arrays.values()]}')
        if (arrays['frequency'] < 0.0).any():
            raise ValueError(f'frequency must be >= 0 Hz, got {arrays["frequency"]}')
        for name, array in arrays.items():
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        # Constants of sample(), which runs at every plant step.
        omega = 2.0 * np.pi * self.frequency
        object.__setattr__(self, '_omega', omega)
        object.__setattr__(self, '_speed', self.amplitude * omega)
        object.__setattr__(self, '_curvature', self.amplitude * omega**2)

    @classmethod
    def paper_task(cls) -> 'SinusoidalReference':
        """The paper's task on the iiwa 7: joints 1-6 sinusoids about ``PAPER_TASK_CENTER_DEG``,
        joint 7 at rest (amplitudes, frequencies and margins above)."""
        amplitude = DEG * np.array(PAPER_TASK_AMPLITUDE_DEG)
        return cls(DEG * np.array(PAPER_TASK_CENTER_DEG) - amplitude, amplitude,
                   np.array(PAPER_TASK_FREQUENCY_HZ))

    @property
    def n_joints(self) -> int:
        return self.initial.size

    def envelope(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact extremes over all t: q_d's minimum and maximum [rad], max |q̇_d| [rad/s] and
        max |q̈_d| [rad/s²], (n,) each."""
        far = self.initial + 2.0 * self.amplitude
        omega = 2.0 * np.pi * self.frequency
        speed = np.abs(self.amplitude) * omega
        return np.minimum(self.initial, far), np.maximum(self.initial, far), speed, speed * omega

    def check_within(self, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray) -> None:
        """Raise ValueError naming the joints whose motion leaves [q_min, q_max] or |q̇| ≤ qd_max."""
        low, high, speed, _ = self.envelope()
        bad = (low < q_min) | (high > q_max) | (speed > qd_max)
        if bad.any():
            joints = np.flatnonzero(bad)
            raise ValueError(f'reference leaves the limits at joints {joints.tolist()}: range '
                             f'[{low[joints]}, {high[joints]}] rad vs [{np.asarray(q_min)[joints]}, '
                             f'{np.asarray(q_max)[joints]}], speed {speed[joints]} vs '
                             f'{np.asarray(qd_max)[joints]} rad/s')

    def sample(self, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = _as_time(t)
        if t < 0.0:
            return self.initial.copy(), np.zeros(self.n_joints), np.zeros(self.n_joints)
        phase = self._omega * t
        cosine = np.cos(phase)
        return (self.initial + self.amplitude * (1.0 - cosine), self._speed * np.sin(phase),
                self._curvature * cosine)

    def preview(self, times: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        q, qd, _ = self._evaluate(_as_times(times))
        return q, qd

    def _evaluate(self, times: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.maximum(times, 0.0)[:, None]
        omega = 2.0 * np.pi * self.frequency
        started = (times >= 0.0)[:, None]
        phase = omega * t
        q = self.initial + self.amplitude * (1.0 - np.cos(phase))
        qd = self.amplitude * omega * np.sin(phase)
        qdd = np.where(started, self.amplitude * omega**2 * np.cos(phase), 0.0)
        return q, qd, qdd


class TrajectoryReference:
    """Piecewise-cubic Hermite interpolation of waypoints (see the module docstring).

    :param times: waypoint times [s], (K,), K ≥ 2, strictly increasing.
    :param positions: (K, n) [rad].
    :param velocities: (K, n) [rad/s], or None for the clamped C² spline's velocities.
    """

    def __init__(self, times: np.ndarray, positions: np.ndarray,
                 velocities: Optional[np.ndarray] = None) -> None:
        # imported here: scipy.interpolate brings scipy.optimize, 0.3 s of CPU at the start of
        # every process that imports this module, most of which never interpolate
        from scipy.interpolate import CubicHermiteSpline, CubicSpline

        times = _as_times(times)
        if times.size < 2:
            raise ValueError(f'a trajectory needs at least 2 waypoints, got {times.size}')
        if not (np.diff(times) > 0.0).all():
            raise ValueError(f'waypoint times must be strictly increasing, got {times}')
        positions = np.array(positions, dtype=float)
        if positions.ndim != 2 or positions.shape[0] != times.size or positions.shape[1] == 0:
            raise ValueError(f'positions must have shape ({times.size}, n), got {positions.shape}')
        if not np.isfinite(positions).all():
            raise ValueError('positions must be finite')
        if velocities is None:
            self._spline = CubicSpline(times, positions, bc_type='clamped')
        else:
            velocities = np.array(velocities, dtype=float)
            if velocities.shape != positions.shape:
                raise ValueError(f'velocities must have shape {positions.shape}, '
                                 f'got {velocities.shape}')
            if not np.isfinite(velocities).all():
                raise ValueError('velocities must be finite')
            self._spline = CubicHermiteSpline(times, positions, velocities)
        self._derivative = self._spline.derivative()
        self._second = self._derivative.derivative()
        self.times, self.positions = times, positions
        self.n_joints = positions.shape[1]

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def sample(self, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, qd, qdd = self._evaluate(np.array([_as_time(t)]))
        return q[0], qd[0], qdd[0]

    def preview(self, times: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        q, qd, _ = self._evaluate(_as_times(times))
        return q, qd

    def _evaluate(self, times: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        clamped = np.clip(times, self.times[0], self.times[-1])
        inside = ((times >= self.times[0]) & (times <= self.times[-1]))[:, None]
        q = self._spline(clamped)
        qd = np.where(inside, self._derivative(clamped), 0.0)
        qdd = np.where(inside, self._second(clamped), 0.0)
        return q, qd, qdd
