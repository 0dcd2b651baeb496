"""The FL controller with online GP compensation, as one ROS-free object (eqs. 10, 12, 13).

Per step k, with the measured state x_k and the planned q̈_d,k::

    f_k = f(q_k, q̇_k, q̈_d,k)            the learner's mean (eq. 13), 0 while compensation is off
    τ_k = M̂(q_k) q̈_d,k + η̂(q_k, q̇_k) + f_k                                          (eq. 10)

Samples (eq. 12) arrive one per transition, indexed by the step they start at. Sample i can exist
only after x_{i+1}, so the controller learns with a fixed delay d ≥ 1: before computing τ_k it has
absorbed exactly the samples i ≤ k − d that it learns from — every ``stride``-th (i a multiple of
the stride). Consecutive samples at 1 kHz are 1 ms apart and nearly the same; learning from every
few costs a fraction of the CPU (a sparse-GP update is the loop's most expensive operation) and
loses little (``bench gp``: accuracy and cost against stride). The learner's state at every step
is then a function of
the data alone, not of message timing, which is what makes a lockstep run reproducible; the node
waits (lockstep) until those samples are in (:meth:`missing_sample`).

The controller node and the in-process composition (fl_sim.closed_loop) both drive this object.
"""

import dataclasses
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Dict, Optional, Protocol

import numpy as np

from fl_learning.feedback_linearization import FLTorque, fl_torque
from fl_learning.fit_scheduler import FitScheduler
from fl_learning.gp import LearnerConfig, OnlineLearner, SparseConfig
from fl_learning.robot_model import RobotModel


class Compensator(Protocol):
    """The online regressor f of eq. (13); fl_learning.gp.OnlineLearner is one."""

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """f(q, q̇, q̈), (n,) [N m]."""

    def absorb(self, x: np.ndarray, y: np.ndarray) -> object:
        """Learn one sample: x = (q, q̇, q̈_g) of shape (3n,), y = Y of shape (n,)."""

    def reset(self) -> None:
        """Forget everything learned."""


TARGET_RMS_SAMPLES = LearnerConfig().residual_time_constant  # averaging of target_rms
SPARSE_CAPACITY = 300   # the controller's sparse GP size (LearningSettings)


@dataclass(frozen=True)
class QueuedSample:
    x: Optional[np.ndarray]   # (q_i, q̇_i, q̈_g,i), (3n,); None if unusable
    y: Optional[np.ndarray]   # Y_i (n,) [N m]
    usable: bool


@dataclass(frozen=True)
class ControlStep:
    """One computed command: torques [N m] and the prediction time [µs]."""

    torque: FLTorque
    compensation: np.ndarray
    predict_time_us: float


class CompensatedFL:
    """FL law plus learner, with the fixed-delay sample schedule (module docstring).

    :param learner: the online GP, or None for plain FL (eq. 6).
    :param scheduler: the hyperparameter fit schedule of ``learner`` (None: no fits).
    :param sample_delay: d ≥ 1 [steps].
    :param stride: learn from the samples whose index is a multiple of it (≥ 1).
    :param in_order: absorb samples strictly in index order, never past a missing one (lockstep:
        the caller waits for it, so the learner sees one fixed sequence); False skips samples
        that did not arrive (realtime).
    """

    def __init__(self, model: RobotModel, learner: Optional[Compensator],
                 scheduler: Optional[FitScheduler] = None, sample_delay: int = 2,
                 stride: int = 1, in_order: bool = True) -> None:
        if sample_delay < 1:
            raise ValueError(f'sample_delay must be >= 1 step (sample k needs x_k+1), got {sample_delay}')
        if stride < 1:
            raise ValueError(f'stride must be >= 1, got {stride}')
        self.stride = stride
        self.model = model
        self.learner = learner
        self.scheduler = scheduler
        self.sample_delay = sample_delay
        self.in_order = in_order
        self.learning = learner is not None
        self.compensation = learner is not None
        self._queue: Dict[int, QueuedSample] = {}
        self._first: Optional[int] = None   # first step this controller answered
        self._through = -1                  # highest index absorbed (or skipped)
        self.skipped_unusable = 0
        self.absorbed = 0
        self.update_time_us = 0.0
        self._target_mean_square = np.zeros(model.n)
        self._targets = 0

    def reset(self) -> None:
        """Forget learned data and queued samples (the learner restarts empty)."""
        if self.learner is not None:
            self.learner.reset()
        if self.scheduler is not None:
            self.scheduler.reset()
        self._queue.clear()

    def queue(self, index: int, x: Optional[np.ndarray], y: Optional[np.ndarray], usable: bool) -> None:
        """Hold sample ``index`` until the step that may use it (ignored if already past or not
        one the controller learns from)."""
        if index > self._through and index % self.stride == 0:
            self._queue[index] = QueuedSample(x, y, usable)

    def _next_index(self) -> int:
        """Index of the next sample to absorb: the next multiple of the stride not yet taken."""
        start = max(self._through + 1, self._first or 0)
        return -(-start // self.stride) * self.stride

    def missing_sample(self, k: int) -> Optional[int]:
        """Index of a sample that must be absorbed before step k but has not arrived, or None."""
        if not self.learning:
            return None
        if self._first is None:
            self._first = k
        for index in range(self._next_index(), k - self.sample_delay + 1, self.stride):
            if index not in self._queue:
                return index
        return None

    def absorb_through(self, index: int) -> int:
        """Absorb the queued samples up to ``index`` in index order; returns how many were offered.

        In order (``in_order``), absorption stops before the first sample that has not arrived;
        otherwise missing samples are skipped.
        """
        if not self.learning:
            self._queue = {i: s for i, s in self._queue.items() if i > index}
            self._through = max(self._through, index)
            return 0
        offered = 0
        for i in sorted(i for i in self._queue if i <= index):
            if i < self._next_index():          # from before this controller's first step
                del self._queue[i]
                continue
            if self.in_order and i != self._next_index():
                break
            sample = self._queue.pop(i)
            self._through = i
            if not sample.usable:
                self.skipped_unusable += 1
                continue
            self._track_target(sample.y)
            began = time.perf_counter()
            self.learner.absorb(sample.x, sample.y)
            if self.scheduler is not None:
                self.scheduler.poll()
            self.update_time_us = (time.perf_counter() - began) * 1e6
            self.absorbed += 1
            offered += 1
        return offered

    def _track_target(self, y: np.ndarray) -> None:
        self._targets += 1
        weight = 1.0 / min(self._targets, TARGET_RMS_SAMPLES)
        self._target_mean_square += weight * (y * y - self._target_mean_square)

    @property
    def target_rms(self) -> np.ndarray:
        """Running RMS (n,) [N m] of the learning targets Y, averaged like the learner's residual
        RMS, so that residual_rms / target_rms is the relative online prediction error."""
        return np.sqrt(self._target_mean_square)

    def prepare(self, k: int) -> int:
        """Absorb what step k may use (samples ≤ k − d); call before :meth:`command`."""
        if self._first is None:
            self._first = k
        return self.absorb_through(k - self.sample_delay)

    def command(self, q: np.ndarray, qd: np.ndarray, qdd_desired: np.ndarray) -> ControlStep:
        """τ (eq. 10) at the measured state for the planned acceleration."""
        began = time.perf_counter()
        if self.compensation and self.learner is not None:
            compensation = self.learner.predict(q, qd, qdd_desired)
        else:
            compensation = np.zeros(self.model.n)
        predicted = time.perf_counter()
        return ControlStep(fl_torque(self.model, q, qd, qdd_desired, compensation), compensation,
                           (predicted - began) * 1e6)


@dataclass(frozen=True)
class LearningSettings:
    """How the controller learns; the controller node's parameters have these defaults (and the
    dataset node's ``sample_window``).

    Times are in seconds of sim time and converted to sample counts with ``rate`` / ``stride``.
    Chosen on the paper's task with ``scripts/fl_study`` (20 s in-process runs on eight
    perturbed arms; the last 5 s's RMS error of the worst moving joint against nominal FL; the
    README's *Across arms* compares these defaults with the earlier ones, gp-previous):

    * the sparse GP's size: a novelty threshold of 1e-3 and room for 300 points. The module's
      1e-2 stopped adding points well short of 200 on this task, and its compensation error
      was several times the exact GP's. Lowering it did more than any other setting tried:
      forgetting rates from 1e-4 to 3e-3, strides of 4 to 20, and 400 points;
    * a 2 s delay from a fit's start to its use (5 s was worse), and a stride of 4 (shorter was
      worse);
    * the velocity features' width w = 0.1 rad/s, chosen on arms 0-3 and checked on 4-7 among
      0.02-0.3 rad/s;
    * after a detected change (a payload), a residual model: what was learnt stays as a frozen
      base and a new part learns the difference. Replacing the model by one fitted on the
      samples since the change was worse than nominal FL on most arms with the payload
      scenario's payload (README, *Across arms, with a payload*: gp-replace); without a payload
      the two do the same.
    """

    gp: str = 'sparse'               # sparse (bounded cost) | exact (the paper's GP) | none
    capacity: int = 0                # most GP points (0: SPARSE_CAPACITY, or the exact GP's default)
    forgetting_rate: float = SparseConfig.forgetting_rate      # δ of the sparse GP [1 / sample]
    novelty_threshold: float = 1e-3  # the sparse GP adds x when max_j γ_j / σ_f,j² exceeds it
    sample_delay: int = 2            # d [steps]
    stride: int = 4                  # learn from every stride-th sample
    rate: float = 1000.0             # plant steps per sim second [Hz]
    first_fit_at: float = 2.0        # learning before the first hyperparameter fit [s] (0: never)
    refit_every: float = 5.0         # learning between fits [s] (0: no refits)
    fit_window: float = 10.0         # samples retained for fits [s]
    fit_apply_delay: float = 2.0     # from a fit's start to its result taking effect [s]
    max_fits: int = 2                # fits the schedule may start (0: no limit)
    acceleration_scale: float = 10.0  # GP input scale of q̈ [rad/s²]
    change_ratio: float = 4.0        # residual jump that means changed dynamics (0: off)
    change_fit_after: float = 1.0    # after a change: learning before its fit (replace), detector rest [s]
    velocity_feature_width: float = 0.1  # w of the GP inputs tanh(q̇ / w) [rad/s] (0: off)
    hand_over: bool = False          # a fit's model catches up before it is used (LearnerConfig)
    change_response: str = 'residual'  # after a detected change: residual | replace (LearnerConfig)
    sample_window: int = 1           # transitions averaged into one sample (the dataset node's)

    def samples(self, seconds: float) -> int:
        """Learner samples in ``seconds`` of sim time."""
        return round(seconds * self.rate / self.stride)

    def learner_config(self) -> LearnerConfig:
        defaults = LearnerConfig()
        sparse = dataclasses.replace(defaults.sparse, capacity=self.capacity or SPARSE_CAPACITY,
                                     forgetting_rate=self.forgetting_rate,
                                     novelty_threshold=self.novelty_threshold)
        exact = defaults.exact
        if self.capacity:
            exact = dataclasses.replace(exact, capacity=self.capacity)
        return LearnerConfig(model=self.gp, sparse=sparse, exact=exact,
                             first_fit_after=self.samples(self.first_fit_at),
                             refit_every=self.samples(self.refit_every),
                             window=max(2, self.samples(self.fit_window)),
                             change_ratio=self.change_ratio,
                             change_samples=max(2, self.samples(self.change_fit_after)),
                             velocity_feature_width=self.velocity_feature_width,
                             hand_over=self.hand_over, change_response=self.change_response)


def input_scales(model: RobotModel, acceleration_scale: float) -> np.ndarray:
    """GP input scales s_x for (q, q̇, q̈): half the position range, the velocity limit and
    ``acceleration_scale``, so that every normalised input spans about [-1, 1]."""
    limits = model.limits
    return np.concatenate([0.5 * (limits.position_upper - limits.position_lower),
                           limits.velocity, np.full(model.n, acceleration_scale)])


def build_controller(model: RobotModel, settings: LearningSettings,
                     executor: Optional[Executor] = None, blocking: bool = True,
                     in_order: bool = True, learner: Optional[OnlineLearner] = None) -> CompensatedFL:
    """The controller of ``settings``: a new learner (or ``learner``, e.g. loaded from a file)
    and its fit schedule, run through ``executor`` (None: synchronously)."""
    if settings.gp == 'none':
        return CompensatedFL(model, None, None, settings.sample_delay, settings.stride, in_order)
    if learner is None:
        learner = OnlineLearner(model.n, input_scales(model, settings.acceleration_scale),
                                settings.learner_config())
    scheduler = FitScheduler(learner, settings.samples(settings.fit_apply_delay), executor,
                             blocking, settings.max_fits)
    return CompensatedFL(model, learner, scheduler, settings.sample_delay, settings.stride, in_order)
