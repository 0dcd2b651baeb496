"""The simulated arm: true dynamics, torque saturation, ZOH integration, encoder, ground truth.

At every period T the plant takes a torque command τ_cmd,k, saturates it at the effort limits,
τ_k = clip(τ_cmd,k, −τ_max, τ_max), holds τ_k over [t_k, t_{k+1}) and integrates the true dynamics

    M(q) q̈ + η(q, q̇) + τ_f(q̇) = τ_k                                             (eqs. 1, 4, 5)

where M, η are the nominal model perturbed per link (:mod:`fl_sim.true_model`, plus the payload once
attached, :mod:`fl_sim.payload`) and τ_f the joint friction (:mod:`fl_sim.friction`). The integrator
is ``rk4`` (default, ``substeps`` sub-steps) or ``zoh_exact`` (:mod:`fl_sim.integrators`). Position and
velocity limits are not enforced (no mechanical stops): keeping the arm inside them is the planner's job.

For evaluation only, each step also reports ground truth of step k (fl_msgs/GroundTruth):
q̈_mean = (q̇_{k+1} − q̇_k)/T, q̈_start = q̈(t_k), and the mismatch torque at t_k

    (M − M̂) q̈_start + (η − η̂) + τ_f(q̇_k)                                         (eqs. 4, 5, 9)

evaluated from both models (inverse dynamics of each at q̈_start, not from τ), so that tests of the
learning target against it are not circular. No controller or estimator may read these.

RK4 sub-steps adapt to the friction's stiffness, step by step. Below ≈ v_ε the smoothed friction
acts as a damper of slope D = b + τ_s/v_ε (fl_sim.friction); on the arm it gives the velocity
dynamics eigenvalues up to λ = λ_max(M(q)⁻¹ D), which depend strongly on the configuration: ≈1.3e3
1/s along the paper's task, ≈1.6e4 1/s at q = 0, where axes 1, 3, 5, 7 align and the identified
link inertias about them are tiny. RK4 is stable for real eigenvalues with h|λ| < 2.78, so each step
uses s_k = max(``substeps``, ⌈T λ_k / ``RK4_STABILITY_TARGET``⌉) sub-steps, λ_k evaluated once
at (q_k, true model) — a deterministic function of the state. The minimum, 4 sub-steps (h = 250 µs),
keeps the energy of the freely falling arm without friction within 1e-6 relative over 10 s (tests,
bench); along the task the minimum is what runs.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fl_learning.robot_model import RobotModel
from fl_learning.validation import finite_vector
from fl_sim.encoder import Encoder, EncoderNoise
from fl_sim.friction import FrictionParameters, friction_torque
from fl_sim.integrators import INTEGRATORS, rk4
from fl_sim.payload import Payload, with_payload
from fl_sim.true_model import perturbed_model

RK4_SUBSTEPS = 4
RK4_STABILITY_TARGET = 2.0  # h|λ| kept at most this (RK4: < 2.78 on the real axis)
STIFFNESS_REFRESH = 0.01    # rad: re-evaluate the friction stiffness after moving this far


@dataclass(frozen=True)
class PlantConfig:
    """Simulation settings; every random draw derives from ``seed``.

    :param period: control period T [s].
    :param integrator: ``'rk4'`` or ``'zoh_exact'``.
    :param substeps: least RK4 sub-steps per period; more when the friction is stiff at the
        current configuration (module docstring). Ignored by ``zoh_exact``.
    :param seed: seeds the parameter perturbation and (independently) the encoder noise.
    :param deviation: relative per-parameter deviation of the true model from the nominal one.
    :param friction: friction coefficients; None → :meth:`FrictionParameters.from_model` (URDF).
    :param friction_enabled: False simulates the arm without friction.
    :param payload: payload at the tip frame, or None.
    :param encoder_noise: noise of the measured state, or None for exact readings.
    :param initial_q: q(0) [rad]; None → midpoint of the position limits.
    :param initial_qd: q̇(0) [rad/s]; None → zeros.
    """

    period: float = 1e-3
    integrator: str = 'rk4'
    substeps: int = RK4_SUBSTEPS
    seed: int = 0
    deviation: float = 0.2
    friction: FrictionParameters | None = None
    friction_enabled: bool = True
    payload: Payload | None = None
    encoder_noise: EncoderNoise | None = None
    initial_q: np.ndarray | None = None
    initial_qd: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.period) and self.period > 0.0):
            raise ValueError(f'period must be > 0 s, got {self.period}')
        if self.integrator not in INTEGRATORS:
            raise ValueError(f'integrator must be one of {sorted(INTEGRATORS)}, got {self.integrator!r}')
        if not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {self.substeps}')
        if not 0.0 <= self.deviation < 1.0:
            raise ValueError(f'deviation must be in [0, 1), got {self.deviation}')


@dataclass(frozen=True)
class StepResult:
    """What one plant step did, and ground truth of step k (the interval [t_k, t_{k+1}))."""

    k: int
    t: float                      # t_k [s]
    tau_applied: np.ndarray       # τ_k after saturation [N m]
    saturated: np.ndarray         # bool mask: |τ_cmd| exceeded the effort limit
    qdd_mean: np.ndarray          # (q̇_{k+1} − q̇_k) / T [rad/s²]
    qdd_start: np.ndarray         # true q̈(t_k) [rad/s²]
    mismatch_torque: np.ndarray   # (M − M̂) q̈_start + (η − η̂) + τ_f at t_k [N m]
    friction_torque: np.ndarray   # τ_f(q̇_k) [N m]
    position: np.ndarray          # true q_k [rad]
    velocity: np.ndarray          # true q̇_k [rad/s]
    payload_attached: bool
    substeps: int                 # integrator sub-steps this step used


class Plant:
    """The simulated arm. Holds the true model (for integration) and the nominal one (ground truth)."""

    def __init__(self, nominal: RobotModel, config: PlantConfig = PlantConfig()) -> None:
        """Build the true arm from ``nominal`` by the seeded perturbation of ``config``.

        :raises ValueError: on friction parameters or initial states of the wrong size, or a model
            without positive effort limits.
        """
        if (nominal.limits.effort <= 0.0).any():
            raise ValueError(f'every joint needs a positive effort limit, got {nominal.limits.effort}')
        perturbation_seed, encoder_seed = np.random.SeedSequence(config.seed).spawn(2)
        self.nominal = nominal
        self.config = config
        self.true_model = perturbed_model(nominal, config.deviation, np.random.default_rng(perturbation_seed))
        self.loaded_model = None if config.payload is None else with_payload(self.true_model, config.payload)
        self.friction = None
        if config.friction_enabled:
            self.friction = config.friction if config.friction is not None else FrictionParameters.from_model(nominal)
            if self.friction.n != nominal.n:
                raise ValueError(f'friction parameters are for {self.friction.n} joints, the model has {nominal.n}')
        n = nominal.n
        limits = nominal.limits
        self.k = 0
        self.q = (0.5 * (limits.position_lower + limits.position_upper) if config.initial_q is None
                  else finite_vector('initial_q', config.initial_q, n).copy())
        self.qd = np.zeros(n) if config.initial_qd is None else finite_vector('initial_qd', config.initial_qd, n).copy()
        self._integrate = INTEGRATORS[config.integrator]
        # √D of the friction's damping slope at rest (module docstring), for the RK4 sub-steps.
        self._friction_root_slope = (None if self.friction is None else np.sqrt(
            self.friction.viscous + self.friction.static / self.friction.smoothing_velocity))
        self._stiffness_at = self._stiffness_model = None
        self._stiffness_substeps = config.substeps
        self._encoder = Encoder(config.encoder_noise, np.random.default_rng(encoder_seed))
        self._reading = self._encoder.read(self.q, self.qd)

    @property
    def t(self) -> float:
        """Current time t_k = k T [s]."""
        return self.k * self.config.period

    @property
    def payload_attached(self) -> bool:
        """Whether the payload is on the arm during the current step."""
        return self.loaded_model is not None and self.t >= self.config.payload.attach_time

    @property
    def dynamics_model(self) -> RobotModel:
        """The true model in effect for the current step (with the payload once attached)."""
        return self.loaded_model if self.payload_attached else self.true_model

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Encoder reading (q, q̇) of the current state; the same reading until the next step."""
        q, qd = self._reading
        return q.copy(), qd.copy()

    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """τ_f(q̇) of the simulated joints [N m] (zeros when friction is disabled)."""
        return np.zeros(self.nominal.n) if self.friction is None else friction_torque(self.friction, qd)

    def mismatch_torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                        friction: np.ndarray | None = None) -> np.ndarray:
        """What the a priori model misses at (q, q̇, q̈) in the current step [N m]:
        (M − M̂) q̈ + (η − η̂) + τ_f = RNEA_true(q, q̇, q̈) − RNEA_nominal(q, q̇, q̈) + τ_f(q̇),
        the f of exact FL (eq. 10), independent of τ. ``friction``: τ_f(q̇) if already known."""
        true = self.dynamics_model
        if friction is None:
            friction = self.friction_torque(qd)
        return (pin.rnea(true.model, true.data, q, qd, qdd)
                - pin.rnea(self.nominal.model, self.nominal.data, q, qd, qdd) + friction)

    def substeps(self, model: RobotModel) -> int:
        """RK4 sub-steps for the current step: the configured least number, more if the friction's
        damping at q_k, λ_max(M⁻¹ D) = λ_max(D^½ M⁻¹ D^½), needs it (module docstring).

        λ is re-evaluated once the arm has moved ``STIFFNESS_REFRESH`` rad from where it last
        was (it changes slowly with q; the target keeps a 39 % margin to the stability limit).
        """
        root = self._friction_root_slope
        if root is None or self.config.integrator != 'rk4':
            return self.config.substeps
        if (self._stiffness_at is None or model is not self._stiffness_model
                or np.abs(self.q - self._stiffness_at).max() > STIFFNESS_REFRESH):
            inverse = np.linalg.inv(model.mass_matrix(self.q))
            stiffness = np.linalg.eigvalsh(root[:, None] * inverse * root[None, :])[-1]
            self._stiffness_substeps = max(self.config.substeps, int(np.ceil(
                self.config.period * stiffness / RK4_STABILITY_TARGET)))
            self._stiffness_at, self._stiffness_model = self.q.copy(), model
        return self._stiffness_substeps

    def step(self, tau_command: np.ndarray) -> StepResult:
        """Apply ``tau_command`` (saturated) for one period and advance the state to t_{k+1}.

        :raises ValueError: if ``tau_command`` has the wrong shape or is not finite (state unchanged).
        :raises FloatingPointError: if the integration produced a non-finite state (state unchanged).
        """
        tau = finite_vector('tau_command', tau_command, self.nominal.n)
        effort = self.nominal.limits.effort
        tau_applied = np.clip(tau, -effort, effort)
        true = self.dynamics_model
        model, data = true.model, true.data

        def acceleration(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            return pin.aba(model, data, q, qd, tau_applied - self.friction_torque(qd))

        substeps = self.substeps(true)
        q_next, qd_next, qdd_start = self._integrate(acceleration, self.q, self.qd, self.config.period,
                                                     substeps)
        if not (np.isfinite(q_next).all() and np.isfinite(qd_next).all()):
            raise FloatingPointError(f'integration diverged at t = {self.t} s (state kept at t_k)')
        friction = self.friction_torque(self.qd)
        mismatch = self.mismatch_torque(self.q, self.qd, qdd_start, friction)
        result = StepResult(k=self.k, t=self.t, tau_applied=tau_applied, saturated=np.abs(tau) > effort,
                            qdd_mean=(qd_next - self.qd) / self.config.period, qdd_start=qdd_start,
                            mismatch_torque=mismatch, friction_torque=friction, position=self.q,
                            velocity=self.qd, payload_attached=self.payload_attached,
                            substeps=substeps)
        self.q, self.qd = q_next, qd_next
        self.k += 1
        self._reading = self._encoder.read(self.q, self.qd)
        return result


def warm_up() -> None:
    """Compile the plant step's loops (friction, RK4 stages) now, or load them from numba's cache,
    so that no plant process compiles them while the graph starts (``scripts/setup``)."""
    friction = FrictionParameters(*np.ones((5, 1)))
    rk4(lambda q, qd: -friction_torque(friction, qd), np.zeros(1), np.ones(1), 1e-3, 1)
