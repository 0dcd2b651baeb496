"""The simulated arm: true dynamics, torque saturation, ZOH integration, encoder, ground truth.

At every period T the plant takes a torque command τ_cmd,k, saturates it at the effort limits,
τ_k = clip(τ_cmd,k, −τ_max, τ_max), holds τ_k over [t_k, t_{k+1}) and integrates the true dynamics

    M(q) q̈ + η(q, q̇) + τ_f(q̇) = τ_k                                             (eqs. 1, 4, 5)

where M, η are the nominal model perturbed per link (:mod:`fl_sim.true_model`, plus the payload once
attached, :mod:`fl_sim.payload`) and τ_f the joint friction (:mod:`fl_sim.friction`). The integrator
is ``rk4`` (default, ``substeps`` sub-steps) or ``zoh_exact`` (:mod:`fl_sim.integrators`).

The position limits are hard stops, as the mechanical end stops of an arm: a joint that would pass
one ends the step at it, at rest, by an inelastic impact: the impulse on the stopped joints S only
that brings them to rest, which changes the others' velocities through the coupling,

    q̇⁺ = q̇ − M⁻¹ E (Eᵀ M⁻¹ E)⁻¹ Eᵀ q̇,   E = the columns of I for S,

(the M-orthogonal projection onto q̇_S = 0: kinetic energy never grows). The step reports it
(StepResult.at_stop). No state beyond the limits is ever reached. The brakes (:meth:`Plant.brake`,
engaged by the drive's safety monitor, fl_sim.safety_monitor) hold the arm where it is, q̇ = 0,
whatever the command, until released; the motors then apply no torque.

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

A step is one compiled call (:func:`_advance`): saturation, the integrator's stages with τ_f and
the articulated-body algorithm of :mod:`fl_sim.chain_dynamics` (built once from the models'
constants), and the ground truth's two inverse dynamics. It equals the same step on Pinocchio
(``pin.aba``, ``pin.rnea``, :func:`fl_sim.friction.friction_torque`) to round-off; a model with a
joint the compiled dynamics lack runs on Pinocchio. The plant checks the two agree on one step when
it is built: numba's on-disk cache does not notice edits of compiled functions in other modules, and
a stale compiled step must not run silently.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numba
import numpy as np
import pinocchio as pin

from fl_learning.robot_model import RobotModel
from fl_learning.validation import finite_vector
from fl_sim.chain_dynamics import SerialChain, UnsupportedModel, rnea, workspace
from fl_sim.encoder import Encoder, EncoderNoise, PositionEncoder
from fl_sim.friction import FrictionParameters, friction_torque
from fl_sim.integrators import CHAIN_ROWS, INTEGRATORS, rk4_chain, zoh_exact_chain
from fl_sim.payload import Payload, with_payload
from fl_sim.true_model import perturbed_model

RK4_SUBSTEPS = 4
RK4_STABILITY_TARGET = 2.0  # h|λ| kept at most this (RK4: < 2.78 on the real axis)
STIFFNESS_REFRESH = 0.01    # rad: re-evaluate the friction stiffness after moving this far
AGREEMENT = 1e-9            # compiled vs Pinocchio step at construction: rad, rad/s, N m (relative)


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
    :param position_encoder: measure positions only, quantised, and estimate the velocities
        from them as a driver does (fl_sim.encoder); None: q̇ is measured.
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
    position_encoder: PositionEncoder | None = None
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
    substeps: int                 # integrator sub-steps this step used (0: braked)
    at_stop: np.ndarray           # bool mask: the joint ran into its position limit (hard stop)


class Plant:
    """The simulated arm. Holds the true model (for integration) and the nominal one (ground truth).

    The compiled step reads the models' constants once, when the plant is built: later edits of
    ``true_model``, ``loaded_model`` or ``nominal`` do not reach it.
    """

    def __init__(self, nominal: RobotModel, config: PlantConfig = PlantConfig()) -> None:
        """Build the true arm from ``nominal`` by the seeded perturbation of ``config``.

        :raises ValueError: on friction parameters or initial states of the wrong size, an initial
            position beyond the limits, or a model without positive effort limits.
        :raises RuntimeError: if the compiled step disagrees with Pinocchio (module docstring).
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
        if ((self.q < limits.position_lower) | (self.q > limits.position_upper)).any():
            raise ValueError(f'initial_q {self.q.tolist()} is beyond the position limits '
                             f'[{limits.position_lower.tolist()}, {limits.position_upper.tolist()}]')
        self.braked = False
        self._integrate = INTEGRATORS[config.integrator]
        # √D of the friction's damping slope at rest (module docstring), for the RK4 sub-steps.
        self._friction_root_slope = (None if self.friction is None else np.sqrt(
            self.friction.viscous + self.friction.static / self.friction.smoothing_velocity))
        self._stiffness_at = self._stiffness_model = None
        self._stiffness_substeps = config.substeps
        self._chains = _compiled_chains(nominal, self.true_model, self.loaded_model)
        if self._chains is not None:
            self._check_compiled()
        self._encoder = Encoder(config.encoder_noise, np.random.default_rng(encoder_seed),
                                config.position_encoder, config.period)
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
        return self._mismatch(self.dynamics_model, q, qd, qdd,
                              self.friction_torque(qd) if friction is None else friction)

    def _mismatch(self, true: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                  friction: np.ndarray) -> np.ndarray:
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
                or _moved(self.q, self._stiffness_at, STIFFNESS_REFRESH)):
            inverse = np.linalg.inv(model.mass_matrix(self.q))
            stiffness = np.linalg.eigvalsh(root[:, None] * inverse * root[None, :])[-1]
            self._stiffness_substeps = max(self.config.substeps, int(np.ceil(
                self.config.period * stiffness / RK4_STABILITY_TARGET)))
            self._stiffness_at, self._stiffness_model = self.q.copy(), model
        return self._stiffness_substeps

    def brake(self) -> None:
        """Engage the brakes: the arm stops where it is (q̇ = 0) and stays there, whatever the
        commands, until :meth:`release`."""
        self.braked = True
        self.qd = np.zeros(self.nominal.n)
        self._reading = self._encoder.read(self.q, self.qd, advanced=False)

    def release(self) -> None:
        """Release the brakes: the next steps apply their commands again."""
        self.braked = False

    def step(self, tau_command: np.ndarray) -> StepResult:
        """Apply ``tau_command`` (saturated) for one period and advance the state to t_{k+1};
        braked, hold the arm at rest instead (the command is checked, not applied).

        :raises ValueError: if ``tau_command`` has the wrong shape or is not finite (state unchanged).
        :raises FloatingPointError: if the integration produced a non-finite state (state unchanged).
        """
        # A copy: own, writable and contiguous, the one array type _advance is compiled for.
        tau = finite_vector('tau_command', tau_command, self.nominal.n).copy()
        if self.braked:
            return self._braked_step()
        attached = self.payload_attached
        true = self.loaded_model if attached else self.true_model
        substeps = self.substeps(true)
        if self._chains is None:
            values, saturated, finite = self._pinocchio_step(true, self.q, self.qd, tau, substeps)
        else:
            values, saturated, finite = self._compiled_step(self._chains[2 if attached else 1], self.q,
                                                            self.qd, tau, substeps)
        if not finite:
            raise FloatingPointError(f'integration diverged at t = {self.t} s (state kept at t_k)')
        q_next, qd_next, qdd_start, friction, mismatch, tau_applied, qdd_mean = values
        limits = self.nominal.limits
        at_stop = (q_next < limits.position_lower) | (q_next > limits.position_upper)
        if at_stop.any():   # the hard stops (module docstring)
            q_next = np.clip(q_next, limits.position_lower, limits.position_upper)
            qd_next = _impact(true, q_next, qd_next, at_stop)
            qdd_mean = (qd_next - self.qd) / self.config.period
        result = StepResult(k=self.k, t=self.t, tau_applied=tau_applied, saturated=saturated,
                            qdd_mean=qdd_mean, qdd_start=qdd_start, mismatch_torque=mismatch,
                            friction_torque=friction, position=self.q, velocity=self.qd,
                            payload_attached=attached, substeps=substeps, at_stop=at_stop)
        self._advance_to(q_next, qd_next)
        return result

    def _braked_step(self) -> StepResult:
        """A step at rest on the brakes: no motor torque, q̈ = 0; the ground truth's mismatch is
        then the gravity (and static friction) the nominal model misses at q."""
        n, attached = self.nominal.n, self.payload_attached
        zero, clear = np.zeros(n), np.zeros(n, dtype=bool)
        friction = self.friction_torque(zero)
        result = StepResult(k=self.k, t=self.t, tau_applied=zero, saturated=clear, qdd_mean=zero,
                            qdd_start=zero, mismatch_torque=self._mismatch(
                                self.dynamics_model, self.q, zero, zero, friction),
                            friction_torque=friction, position=self.q, velocity=self.qd,
                            payload_attached=attached, substeps=0, at_stop=clear)
        self._advance_to(self.q.copy(), zero.copy())
        return result

    def _advance_to(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.q, self.qd = q, qd
        self.k += 1
        self._reading = self._encoder.read(self.q, self.qd)

    def _compiled_step(self, chain: SerialChain, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                       substeps: int) -> '_Step':
        """One step from (q, q̇) on ``chain`` by :func:`_advance`."""
        nominal, n = self._chains[0], self.nominal.n
        values, saturated = np.empty((_ROWS, n)), np.empty(n, dtype=bool)
        finite = _advance(chain.joints, chain.gravity, nominal.joints, nominal.gravity,
                          None if self.friction is None else self.friction.coefficients,
                          self.nominal.limits.effort, tau, q, qd, self.config.period, substeps,
                          self.config.integrator == 'zoh_exact', values, saturated)
        return values, saturated, finite

    def _pinocchio_step(self, true: RobotModel, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                        substeps: int) -> '_Step':
        """:meth:`_compiled_step` on Pinocchio and :func:`friction_torque`, from Python."""
        effort = self.nominal.limits.effort
        tau_applied = np.clip(tau, -effort, effort)
        model, data = true.model, true.data

        def acceleration(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            return pin.aba(model, data, q, qd, tau_applied - self.friction_torque(qd))

        q_next, qd_next, qdd_start = self._integrate(acceleration, q, qd, self.config.period, substeps)
        friction = self.friction_torque(qd)
        values = (q_next, qd_next, qdd_start, friction, self._mismatch(true, q, qd, qdd_start, friction),
                  tau_applied, (qd_next - qd) / self.config.period)
        return values, np.abs(tau) > effort, bool(np.isfinite(q_next).all() and np.isfinite(qd_next).all())

    def _check_compiled(self) -> None:
        """Compare a probe step (from q_0, q̇ = 0.3 rad/s on every joint, under the nominal gravity
        torque) on the compiled dynamics with the same step on Pinocchio, for each true model.

        :raises RuntimeError: if they differ by more than ``AGREEMENT`` (module docstring).
        """
        n = self.nominal.n
        qd, substeps = np.full(n, 0.3), self.config.substeps
        tau = self.nominal.nonlinear_effects(self.q, np.zeros(n))
        for chain, true in zip(self._chains[1:], (self.true_model, self.loaded_model)):
            if true is None:
                continue
            compiled = self._compiled_step(chain, self.q, qd, tau, substeps)[0]
            reference = self._pinocchio_step(true, self.q, qd, tau, substeps)[0]
            for name, got, expected in zip(('q', 'qd', 'qdd_start', 'friction', 'mismatch'), compiled,
                                           reference):
                if not np.abs(got - expected).max() <= AGREEMENT * max(1.0, np.abs(expected).max()):
                    cache = Path(__file__).parent / '__pycache__'
                    raise RuntimeError(f'the compiled plant step disagrees with Pinocchio in {name}: '
                                       f'{got} vs {expected}. A stale numba cache (it misses edits of '
                                       f'other modules)? Delete {cache}/*.nbi and *.nbc and retry')


def _impact(model: RobotModel, q: np.ndarray, qd: np.ndarray, stopped: np.ndarray) -> np.ndarray:
    """q̇⁺ after the inelastic impact of the joints ``stopped`` on their stops at q (module
    docstring), on ``model``'s inertia."""
    joints = np.flatnonzero(stopped)
    columns = np.linalg.inv(model.mass_matrix(q))[:, joints]          # M⁻¹ E
    after = qd - columns @ np.linalg.solve(columns[joints], qd[joints])
    after[joints] = 0.0   # exactly, not to round-off
    return after


#: Rows of _advance's values: q_{k+1}, q̇_{k+1}, a_k, τ_f(q̇_k) (the integrator's), then the
#: mismatch torque, τ_k, (q̇_{k+1} − q̇_k)/T.
_ROWS = CHAIN_ROWS + 3

_Step = tuple[Sequence[np.ndarray], np.ndarray, bool]
"""A step's values (the rows of ``_ROWS``), saturation mask and whether q_{k+1}, q̇_{k+1} are finite."""


def _compiled_chains(nominal: RobotModel, true: RobotModel, loaded: RobotModel | None
                     ) -> tuple[SerialChain, SerialChain, SerialChain | None] | None:
    """(nominal, true, loaded) chains for the compiled step, or None if one is unsupported."""
    try:
        return (SerialChain.from_model(nominal.model), SerialChain.from_model(true.model),
                None if loaded is None else SerialChain.from_model(loaded.model))
    except UnsupportedModel:
        return None


@numba.njit(cache=True)
def _advance(joints: np.ndarray, gravity: np.ndarray, nominal_joints: np.ndarray,
             nominal_gravity: np.ndarray, friction: np.ndarray | None, effort: np.ndarray,
             command: np.ndarray, q: np.ndarray, qd: np.ndarray, period: float, substeps: int,
             exact: bool, values: np.ndarray, saturated: np.ndarray) -> bool:
    """One plant step on the compiled dynamics: τ_k = clip(τ_cmd, −τ_max, τ_max) held over the period
    (``zoh_exact`` if ``exact``, else ``rk4`` on ``substeps``), and its ground truth into ``values``
    (_ROWS, n), the saturation mask into ``saturated``. Returns whether q_{k+1}, q̇_{k+1} are finite."""
    n = q.shape[0]
    tau = values[CHAIN_ROWS + 1]
    for j in range(n):
        tau[j] = min(max(command[j], -effort[j]), effort[j])
        saturated[j] = abs(command[j]) > effort[j]
    if exact:
        zoh_exact_chain(joints, gravity, friction, tau, q, qd, period, values[:CHAIN_ROWS])
    else:
        rk4_chain(joints, gravity, friction, tau, q, qd, period, substeps, values[:CHAIN_ROWS])
    finite = np.isfinite(values[:2]).all()
    # The last row holds RNEA_nominal until it becomes (q̇_{k+1} − q̇_k)/T.
    qdd_start, mismatch, last = values[2], values[CHAIN_ROWS], values[CHAIN_ROWS + 2]
    work = workspace(n)
    rnea(joints, gravity, q, qd, qdd_start, mismatch, work)
    rnea(nominal_joints, nominal_gravity, q, qd, qdd_start, last, work)
    for j in range(n):
        mismatch[j] = mismatch[j] - last[j] + values[3, j]
        last[j] = (values[1, j] - qd[j]) / period
    return finite


@numba.njit(cache=True)
def _moved(q: np.ndarray, anchor: np.ndarray, distance: float) -> bool:
    """Whether max_j |q_j − anchor_j| > ``distance``."""
    for j in range(q.shape[0]):
        if abs(q[j] - anchor[j]) > distance:
            return True
    return False


def warm_up() -> None:
    """Compile the plant step (both integrators, with and without friction) and the stiffness check
    now, or load them from numba's cache, so that no plant process compiles them while the graph
    starts (``scripts/setup``): a one-joint arm steps twice in each configuration."""
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), 'joint', np.ones(1), np.ones(1),
                           -np.ones(1), np.ones(1))
    model.appendBodyToJoint(joint, pin.Inertia(1.0, np.ones(3), np.eye(3)), pin.SE3.Identity())
    model.addBodyFrame('link', joint, pin.SE3.Identity(), model.addJointFrame(joint))
    arm = RobotModel(model)
    friction = FrictionParameters(*np.ones((5, 1)))
    for integrator in INTEGRATORS:
        for enabled in (True, False):
            config = PlantConfig(integrator=integrator, friction=friction, friction_enabled=enabled)
            plant = Plant(arm, config)
            for _ in range(2):
                plant.step(np.zeros(1))
    chain, zero = SerialChain.from_model(model), np.zeros(1)
    chain.inverse_dynamics(zero, zero, chain.forward_dynamics(zero, zero, zero))
