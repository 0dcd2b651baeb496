"""How the graph learns: settings (the learner and dataset nodes' parameter defaults) and builders.

Both the learner node and the in-process composition (fl_sim.composition) build their learner
here, so they learn with the same model, schedule and fits.
"""

import dataclasses
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Optional

import numpy as np

from fl_learning.fit_scheduler import FitScheduler
from fl_learning.gp import LearnerConfig, OnlineLearner, SparseConfig
from fl_learning.learning import ScheduledLearner, VersionSchedule
from fl_learning.robot_model import RobotModel

SPARSE_CAPACITY = 300   # the learner's sparse GP size (LearningSettings)


@dataclass(frozen=True)
class LearningSettings:
    """How the graph learns; the learner node's parameters have these defaults (and the dataset
    node's ``sample_window`` and ``stride``).

    Times are in seconds of sim time and converted to steps with ``rate`` and to sample counts
    with ``rate`` / ``stride``. Chosen on the paper's task with ``scripts/fl_study`` (20 s
    in-process runs on eight perturbed arms; the last 5 s's RMS error of the worst moving joint
    against nominal FL; the README's *Across arms* compares these defaults with other values):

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
      the two do the same;
    * a model version every 10 ms, used 10 ms after its last sample (fl_learning.learning):
      the learner runs in another process beside the 1 kHz loop, and a version (86 kB at the
      sparse GP's size) per step would be a message per step. On eight arms (seeds 0-7) the
      worst joint's median ratio was 0.079 with a version every step, 0.068 every 10 ms, 0.081
      every 20 ms, 0.095 every 25 ms and 0.21 every 50 ms (arms within 10 %: 6, 7, 5, 5, 1 of
      8); the delay mattered less (0.078 at 10 ms with a 2 ms delay). A version every 10 ms
      costs the graph about 0.4 CPU-s per sim second more than one every 50 ms (the model's
      traffic, its reading and its recording) and makes the bags about twice as large.
    """

    gp: str = 'sparse'               # sparse (bounded cost) | exact (the paper's GP) | none
    capacity: int = 0                # most GP points (0: SPARSE_CAPACITY, or the exact GP's default)
    forgetting_rate: float = SparseConfig.forgetting_rate      # δ of the sparse GP [1 / sample]
    novelty_threshold: float = 1e-3  # the sparse GP adds x when max_j γ_j / σ_f,j² exceeds it
    model_period: float = 0.01       # between model versions P [s]
    model_delay: float = 0.01        # from a version's last sample to its first use D [s]
    stride: int = 4                  # learn from every stride-th sample (the dataset makes those)
    rate: float = 1000.0             # plant steps per sim second [Hz]
    first_fit_at: float = 2.0        # learning before the first hyperparameter fit [s] (0: never)
    refit_every: float = 5.0         # learning between fits [s] (0: no refits)
    fit_window: float = 10.0         # samples retained for fits [s]
    fit_apply_delay: float = 2.0     # from a fit's start to its result taking effect [s]
    fit_samples: int = LearnerConfig.fit_samples  # samples a fit uses, spread over its window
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

    def schedule(self) -> VersionSchedule:
        """The model versions' period and delay in steps (at least one each).

        :raises ValueError: if either is below one step at ``rate``.
        """
        return VersionSchedule(round(self.model_period * self.rate),
                               round(self.model_delay * self.rate))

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
                             fit_samples=self.fit_samples,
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


def build_learner(model: RobotModel, settings: LearningSettings,
                  executor: Optional[Executor] = None, blocking: bool = True,
                  in_order: bool = True,
                  learner: Optional[OnlineLearner] = None) -> Optional[ScheduledLearner]:
    """The learner of ``settings`` for the robot ``model`` (None for ``gp`` none): a new
    :class:`~fl_learning.gp.OnlineLearner` (or ``learner``, e.g. loaded from a file) and its fit
    schedule, run through ``executor`` (None: synchronously; ``blocking``: lockstep).

    :raises ValueError: on settings that do not make a learner (e.g. a model period below one
        step).
    """
    if settings.gp == 'none':
        return None
    if learner is None:
        learner = OnlineLearner(model.n, input_scales(model, settings.acceleration_scale),
                                settings.learner_config())
    scheduler = FitScheduler(learner, settings.samples(settings.fit_apply_delay), executor,
                             blocking, settings.max_fits)
    return ScheduledLearner(learner, scheduler, settings.schedule(), settings.stride, in_order)
