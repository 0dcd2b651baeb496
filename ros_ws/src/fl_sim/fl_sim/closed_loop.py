"""In-process closed loop, no ROS: plant, FL controller with learning, Gramian dataset (eq. 12).

The same data flow as the node graph (paper Fig. 2), in one process and in lockstep: the
correctness and speed reference of the distributed system. It drives the very objects the
nodes drive (fl_learning.controller.CompensatedFL; fl_mpc.settings.PlannedAccelerations for the
MPC), in the order the lockstep graph realises, so that the graph's ``/joint_states`` equal this
loop's states to the last bit. Per step k:

1. measure x_k = (q_k, q̇_k) (encoder);
2. q̈_d,k = qdd_source(k, t_k, q_k, q̇_k)  (the MPC's command valid at t_k, or a stand-in);
3. the learner's model version valid at step k (fl_learning.learning: it has learned from the
   samples its schedule gives it) becomes the controller's compensator, which computes
   τ_k = M̂ q̈_d + η̂ + f_k;
4. plant step (torque saturated at the effort limits);
5. measure x_{k+1}; the dataset's transition k: q̈_g,k = gramian_acceleration(x_k, x_{k+1}),
   Y_k = M̂(q_k)(q̈_d,k − q̈_g,k) + f_k, unusable if the torque saturated; the sample ending at k
   (the mean over the last ``sample_window`` transitions, fl_learning.sample_window) is offered
   to the learner.

All controller-side quantities use measured states only; the log also keeps the plant's ground
truth for evaluation.
"""

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from fl_learning.controller import CompensatedFL
from fl_learning.learning import ScheduledLearner
from fl_learning.sample_window import SampleWindow, transition_values
from fl_learning.validation import finite_vector
from fl_mpc.reference import Reference
from fl_sim.plant import Plant

QddSource = Callable[[int, float, np.ndarray, np.ndarray], np.ndarray]
"""(k, t_k, q_k, q̇_k) measured → q̈_d,k [rad/s²]."""


@dataclass(frozen=True)
class PdTracking:
    """A simple q̈_d source (stand-in for the MPC in tests and benchmarks): PD tracking of a reference.

    q̈_d = q̈_r + K_p (q_r − q) + K_d (q̇_r − q̇), with (q_r, q̇_r, q̈_r) = reference.sample(t);
    K_p [1/s²], K_d [1/s] (defaults: critically damped, natural frequency 10 rad/s).
    """

    reference: Reference
    stiffness: float = 100.0
    damping: float = 20.0

    def __call__(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        q_ref, qd_ref, qdd_ref = self.reference.sample(t)
        return qdd_ref + self.stiffness * (q_ref - q) + self.damping * (qd_ref - qd)


@dataclass(frozen=True)
class ClosedLoopLog:
    """Per-step arrays; row k describes step k. Shapes (steps,) or (steps, n)."""

    t: np.ndarray
    q: np.ndarray                 # true q_k
    qd: np.ndarray                # true q̇_k
    q_measured: np.ndarray
    qd_measured: np.ndarray
    qdd_desired: np.ndarray
    tau: np.ndarray               # τ_FL,k commanded (eq. 10)
    tau_nominal: np.ndarray       # τ̂_FL,k (eq. 6)
    compensation: np.ndarray      # f_k
    qdd_gramian: np.ndarray       # q̈_g,k
    target: np.ndarray            # Y_k (eq. 12)
    samples_absorbed: np.ndarray  # samples the model version of step k had learned from
    # ground truth (plant)
    tau_applied: np.ndarray
    saturated: np.ndarray
    qdd_mean: np.ndarray
    qdd_start: np.ndarray
    mismatch_torque: np.ndarray
    friction_torque: np.ndarray
    payload_attached: np.ndarray


def run_closed_loop(plant: Plant, controller: CompensatedFL, learner: Optional[ScheduledLearner],
                    qdd_source: QddSource, steps: int, sample_window: int = 1) -> ClosedLoopLog:
    """Run ``steps`` control periods from the plant's current state and log them.

    :param controller: the FL law (``CompensatedFL(model)`` for nominal FL, or with a fixed
        compensator); its model is the a priori M̂, η̂ (the plant's ground-truth mismatch is
        relative to ``plant.nominal``: pass the same model for comparable figures).
    :param learner: learns from the samples and gives the controller its compensator, one model
        version after the other; None: the controller's compensator stays.
    :param sample_window: transitions per learning sample (the dataset node's ``sample_window``).
    :raises ValueError: on steps < 1, sample_window < 1, or a q̈_d of the wrong shape.
    """
    if steps < 1:
        raise ValueError(f'steps must be >= 1, got {steps}')
    nominal = controller.model
    n, period = nominal.n, plant.config.period
    columns = {name: np.empty((steps, n)) for name in (
        'q', 'qd', 'q_measured', 'qd_measured', 'qdd_desired', 'tau', 'tau_nominal', 'compensation',
        'qdd_gramian', 'target', 'tau_applied', 'qdd_mean', 'qdd_start', 'mismatch_torque',
        'friction_torque')}
    t = np.empty(steps)
    saturated = np.empty((steps, n), dtype=bool)
    payload = np.empty(steps, dtype=bool)
    absorbed = np.zeros(steps, dtype=int)
    window = SampleWindow(sample_window, sample_window)
    versions = {version.index: version for version in learner.ready()} if learner else {}
    q, qd = plant.measure()
    for row in range(steps):
        k = plant.k
        qdd_desired = finite_vector('qdd_source output', qdd_source(k, plant.t, q, qd), n)
        if learner is not None:
            version = versions[learner.schedule.version_at(k)]
            versions = {index: v for index, v in versions.items() if index >= version.index}
            controller.compensator = version.model
            absorbed[row] = version.samples_absorbed
        step = controller.command(q, qd, qdd_desired)
        truth = plant.step(step.torque.tau)
        q_next, qd_next = plant.measure()
        values = transition_values(nominal, q, qd, q_next, qd_next, qdd_desired, step.compensation,
                                   period)
        usable = not truth.saturated.any()
        for sample in window.add(k, values if usable else None):
            if learner is not None:
                versions.update((v.index, v) for v in learner.offer(sample.index, sample.x,
                                                                     sample.y, sample.usable))
        t[row], saturated[row], payload[row] = truth.t, truth.saturated, truth.payload_attached
        for name, value in (('q', truth.position), ('qd', truth.velocity), ('q_measured', q),
                            ('qd_measured', qd), ('qdd_desired', qdd_desired), ('tau', step.torque.tau),
                            ('tau_nominal', step.torque.tau_nominal), ('compensation', step.compensation),
                            ('qdd_gramian', values.qdd_gramian), ('target', values.target),
                            ('tau_applied', truth.tau_applied), ('qdd_mean', truth.qdd_mean),
                            ('qdd_start', truth.qdd_start), ('mismatch_torque', truth.mismatch_torque),
                            ('friction_torque', truth.friction_torque)):
            columns[name][row] = value
        q, qd = q_next, qd_next
    return ClosedLoopLog(t=t, saturated=saturated, payload_attached=payload, samples_absorbed=absorbed,
                         **columns)
