"""Joint friction τ_f(q̇) of the simulated arm: viscous + Coulomb + Stribeck, sign smoothed (eq. 5).

Per joint, with the sign function replaced by tanh of width v_ε so that the vector field is smooth::

    τ_f(q̇) = b q̇ + [τ_c + (τ_s − τ_c) exp(−(q̇ / v_s)²)] tanh(q̇ / v_ε)

b [N m s/rad] viscous coefficient, τ_c [N m] Coulomb level, τ_s ≥ τ_c [N m] breakaway (static) level,
v_s [rad/s] Stribeck velocity, v_ε [rad/s] smoothing width. τ_f enters the plant as
M q̈ + η + τ_f = τ. Because the bracket is positive and tanh has the sign of q̇, τ_f q̇ ≥ 0: friction
only ever removes energy. The model is memoryless (no pre-sliding / LuGre state); below ≈ v_ε it acts
as a damper of slope ∂τ_f/∂q̇(0) = b + τ_s / v_ε.

Defaults (:meth:`FrictionParameters.from_model`):

* b and τ_c from the URDF ``<dynamics damping friction>`` tags — for the shipped iiwa 7 the values
  Stürz, Affolter & Smith (2017) identified together with the inertias, from the joint torques the
  arm measures on the link side (0.1–0.37 N m s/rad, 0.03–0.32 N m; small next to the torques of a
  20 % inertial mismatch, which reach several N m on joints 2 and 4).
* τ_s = 1.5 τ_c and v_s = 0.2 rad/s: assumed (the identification has no Stribeck term); a breakaway
  level some tens of percent above Coulomb and a Stribeck velocity of a few tenths of rad/s are the
  typical shape for geared joints.
* v_ε = 0.05 rad/s (≈ 2.9 deg/s): well below task velocities, and wide enough that the damping slope
  at rest stays integrable at T = 1 ms. The identified link inertias about the arm's coaxial axes are
  small (smallest eigenvalue of M ≈ 3.7e-4 kg m² at q = 0), so the rest slope b + τ_s/v_ε gives
  eigenvalues of M⁻¹ ∂τ_f/∂q̇ up to ≈1.7e4 1/s. That fixes the RK4 sub-step (:mod:`fl_sim.plant`).
  The explicit ``zoh_exact`` integrator (stable only for T|λ| < 2) can chatter where a joint rests in
  such a configuration: fine for its purpose (the ideal regime of the Gramian identity), not for
  realism. A joint at rest creeps under a constant load τ at ≈ τ / (b + τ_s/v_ε) instead of sticking.

Cost: τ_f runs 4 times per RK4 sub-step, 16 times per plant step. The plant evaluates it inside
its compiled step (:func:`friction_into`, numba's tanh, i.e. libm's); :func:`friction_torque`, for
everyone else, takes NumPy's tanh and compiles the rest (:func:`_friction`). The two tanh differ in
the last bit for about one argument in ten, so the plant's τ_f equals :func:`friction_torque` to
round-off, not to the bit.
"""

from dataclasses import dataclass

import numba
import numpy as np

from fl_learning.robot_model import RobotModel
from fl_learning.validation import finite_vector

STATIC_TO_COULOMB = 1.5
STRIBECK_VELOCITY = 0.2  # rad/s
SMOOTHING_VELOCITY = 0.05  # rad/s


@dataclass(frozen=True)
class FrictionParameters:
    """Per-joint coefficients of τ_f (module docstring); arrays of shape (n,), SI units.

    ``coefficients`` (5, n), derived: the rows b, τ_c, τ_s − τ_c, −1/v_s², 1/v_ε that
    :func:`friction_into` takes.
    """

    viscous: np.ndarray
    coulomb: np.ndarray
    static: np.ndarray
    stribeck_velocity: np.ndarray
    smoothing_velocity: np.ndarray

    def __post_init__(self) -> None:
        if np.ndim(self.viscous) != 1 or np.size(self.viscous) == 0:
            raise ValueError(f'viscous must be a 1-D array of per-joint coefficients, got {self.viscous!r}')
        n = np.size(self.viscous)
        for name in ('viscous', 'coulomb', 'static', 'stribeck_velocity', 'smoothing_velocity'):
            value = finite_vector(name, getattr(self, name), n)
            if (value < 0).any():
                raise ValueError(f'{name} must be >= 0, got {value}')
            object.__setattr__(self, name, value)
        if (self.static < self.coulomb).any():
            raise ValueError(f'static (breakaway) friction {self.static} must be >= coulomb {self.coulomb}')
        if (self.stribeck_velocity <= 0).any() or (self.smoothing_velocity <= 0).any():
            raise ValueError('stribeck_velocity and smoothing_velocity must be > 0 rad/s')
        # Derived constants of the compiled τ_f: the rows b, τ_c, τ_s − τ_c, −1/v_s², 1/v_ε.
        object.__setattr__(self, '_smoothing_gain', 1.0 / self.smoothing_velocity)
        object.__setattr__(self, 'coefficients', np.ascontiguousarray(np.stack([
            self.viscous, self.coulomb, self.static - self.coulomb,
            -1.0 / self.stribeck_velocity**2, self._smoothing_gain])))

    @property
    def n(self) -> int:
        return self.viscous.shape[0]

    @classmethod
    def from_model(cls, model: RobotModel, static_to_coulomb: float = STATIC_TO_COULOMB,
                   stribeck_velocity: float = STRIBECK_VELOCITY,
                   smoothing_velocity: float = SMOOTHING_VELOCITY) -> 'FrictionParameters':
        """Viscous and Coulomb terms from the URDF dynamics tags, Stribeck shape from the defaults."""
        coulomb = model.model.friction.copy()
        n = model.n
        return cls(viscous=model.model.damping.copy(), coulomb=coulomb,
                   static=static_to_coulomb * coulomb,
                   stribeck_velocity=np.full(n, stribeck_velocity),
                   smoothing_velocity=np.full(n, smoothing_velocity))


def friction_torque(params: FrictionParameters, qd: np.ndarray) -> np.ndarray:
    """τ_f(q̇) [N m], elementwise over joints (last axis of ``qd``, any leading batch shape)."""
    qd = np.ascontiguousarray(qd, dtype=float)
    smooth_sign = np.tanh(qd * params._smoothing_gain)
    return _friction(qd.ravel(), smooth_sign.ravel(), params.coefficients).reshape(qd.shape)


@numba.njit(cache=True)
def friction_into(coefficients: np.ndarray, qd: np.ndarray, out: np.ndarray) -> None:
    """out = τ_f(q̇) [N m] of the joint velocities ``qd`` (n,), tanh included (numba's);
    ``coefficients``: :attr:`FrictionParameters.coefficients`."""
    for j in range(qd.shape[0]):
        out[j] = _joint_friction(coefficients, j, qd[j], np.tanh(qd[j] * coefficients[4, j]))


@numba.njit(cache=True)
def _friction(qd: np.ndarray, smooth_sign: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """τ_f of the flat velocities ``qd`` (joint j = index mod n), given tanh(q̇/v_ε); in NumPy's
    order of operations, so the result is the NumPy expression's to the bit."""
    torque = np.empty_like(qd)
    n = coefficients.shape[1]
    for i in range(qd.shape[0]):
        torque[i] = _joint_friction(coefficients, i % n, qd[i], smooth_sign[i])
    return torque


@numba.njit(cache=True)
def _joint_friction(coefficients: np.ndarray, j: int, v: float, smooth_sign: float) -> float:
    """b v + [τ_c + (τ_s − τ_c) exp(v² · (−1/v_s²))] smooth_sign of joint j."""
    c = coefficients
    level = c[1, j] + c[2, j] * np.exp(v * v * c[3, j])
    return c[0, j] * v + level * smooth_sign
