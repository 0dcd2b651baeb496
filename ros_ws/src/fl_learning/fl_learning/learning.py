"""Learning beside the control path: samples in, model versions out, on a fixed schedule.

The controller needs f (eq. 13) at every step, an O(M) evaluation; learning f from the samples
(eq. 12) costs O(M²) per sample plus hyperparameter fits of seconds. So the learner runs beside
the 1 kHz loop (its own node and process) and hands the controller *model versions*: snapshots of
its posterior mean (fl_learning.gp.PosteriorMean), each valid over a stated range of steps, as
the MPC's accelerations are valid from a stated step. With period P and delay D [steps]::

    version j  has learned from the samples i < j P        (those it learns from: i ≡ 0 mod stride)
    version j  is used for the steps  [j P + D, (j + 1) P + D)     (version 0: [0, P + D))

Sample i exists once x_{i+1} is measured (step i + 1), so the samples of version j all exist at
step j P and D ≥ 1 leaves D steps for them to reach the learner and the version to reach the
controller. P = D = 1 is learning sample k − 2 before the command of step k. In lockstep the
learner absorbs the samples in index order as they arrive and makes version j as soon as every
sample i < j P is in (:meth:`ScheduledLearner.offer`), and the controller waits for the version
valid at t_k: what the controller computes is a function of the data alone, in any process
layout, and equals the in-process loop (fl_sim.closed_loop). In realtime the learner absorbs
what has arrived, skips what has not, and the controller uses the newest version it has.
"""

import time
from collections import deque
from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np

from fl_learning.fit_scheduler import FitScheduler
from fl_learning.gp import OnlineLearner, PosteriorMean


#: Update times a :class:`ScheduledLearner` keeps (for percentiles over a status period).
UPDATE_TIMES = 1000


@dataclass(frozen=True)
class VersionSchedule:
    """Which samples a model version has learned from, and when it is used (module docstring).

    :param period: P ≥ 1 [steps] between versions.
    :param delay: D ≥ 1 [steps] from the last sample a version may learn from to its first use.
    """

    period: int
    delay: int

    def __post_init__(self) -> None:
        for name in ('period', 'delay'):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f'{name} must be an integer >= 1 step, got {value!r}')

    def valid_from(self, version: int) -> int:
        """First step of ``version``'s use."""
        return 0 if version == 0 else version * self.period + self.delay

    def valid_until(self, version: int) -> int:
        """The step after ``version``'s last use."""
        return (version + 1) * self.period + self.delay

    def version_at(self, step: int) -> int:
        """The version used for ``step``."""
        return max(0, (step - self.delay) // self.period)

    def samples_before(self, version: int) -> int:
        """``version`` has learned from the samples with an index below this one."""
        return version * self.period


@dataclass(frozen=True)
class ModelVersion:
    """One snapshot of the learned f, and the steps [valid_from, valid_until) it is for."""

    index: int
    valid_from: int
    valid_until: int
    model: PosteriorMean
    samples_absorbed: int


@dataclass(frozen=True)
class _Queued:
    x: Optional[np.ndarray]   # (q, q̇, q̈_g), (3n,); None if unusable
    y: Optional[np.ndarray]   # Y (n,) [N m]


class ScheduledLearner:
    """An :class:`~fl_learning.gp.OnlineLearner` and its fit schedule, making model versions on a
    :class:`VersionSchedule` from the samples offered (module docstring).

    :param scheduler: the learner's hyperparameter fits (None: none).
    :param stride: learn from the samples whose index is a multiple of it (≥ 1): consecutive
        samples at 1 kHz are nearly the same, and a sparse-GP update is the learner's largest cost.
    :param in_order: absorb strictly in index order, never past a missing sample (lockstep: the
        caller waits for it); False skips samples that have not arrived (realtime).
    """

    def __init__(self, learner: OnlineLearner, scheduler: Optional[FitScheduler],
                 schedule: VersionSchedule, stride: int = 1, in_order: bool = True) -> None:
        if stride < 1:
            raise ValueError(f'stride must be >= 1, got {stride}')
        self.learner = learner
        self.scheduler = scheduler
        self.schedule = schedule
        self.stride = stride
        self.in_order = in_order
        self.learning = True
        self._queue: Dict[int, _Queued] = {}
        self._origin: Optional[int] = None   # first sample index offered
        self.next_version = 0
        self._through = -1                   # highest index absorbed or skipped
        self.absorbed = 0
        self.skipped_unusable = 0
        self.update_times_us: deque = deque(maxlen=UPDATE_TIMES)   # the newest absorptions [µs]
        self._target_mean_square = np.zeros(learner.n_joints)
        self._targets = 0

    def reset(self) -> None:
        """Forget what was learned and what is queued; the next versions start from scratch."""
        self.learner.reset()
        if self.scheduler is not None:
            self.scheduler.reset()
        self._queue.clear()

    def offer(self, index: int, x: Optional[np.ndarray], y: Optional[np.ndarray],
              usable: bool) -> List[ModelVersion]:
        """Take sample ``index`` (ignored if already past, or not on the stride), learn what can
        be learnt now, and return the versions that are complete.

        In order, the queued samples are absorbed in index order up to the first missing one,
        and version j is made as soon as every sample before j P is in, before any later one;
        otherwise everything queued is absorbed, and the newest version whose samples have had
        their time to arrive is made (the ones in between are skipped).
        """
        if self._origin is None:
            self._origin = index
        if index > self._through and index % self.stride == 0:
            self._queue[index] = _Queued(x if usable else None, y if usable else None)
        if self.in_order:
            return self.ready()
        for queued in sorted(self._queue):
            self._absorb(queued, self._queue.pop(queued))
        self._through = max(self._through, index)
        newest = (index + 1) // self.schedule.period
        return [self._make(newest)] if newest >= self.next_version else []

    def ready(self) -> List[ModelVersion]:
        """In order: absorb the queued samples that are next, and make each version whose
        samples are all absorbed (version 0 at once); the versions made."""
        made = []
        while True:
            needed = self._first_needed()
            if needed >= self.schedule.samples_before(self.next_version) and (
                    self._origin is not None or self.next_version == 0):
                made.append(self._make(self.next_version))
            elif needed in self._queue:
                self._absorb(needed, self._queue.pop(needed))
            else:
                return made

    def missed(self, index: int) -> Optional[int]:
        """In order, once sample ``index`` has arrived: the earlier sample this learner waits for
        and has not received, which a source sending in index order will never send (None: no
        such sample)."""
        needed = self._first_needed()
        return needed if self.in_order and needed < index and needed not in self._queue else None

    def _first_needed(self) -> int:
        """The next sample on the stride that is neither absorbed nor before the first offered."""
        start = max(self._through + 1, self._origin or 0)
        return -(-start // self.stride) * self.stride

    def _make(self, version: int) -> ModelVersion:
        """Snapshot the model as ``version``."""
        self.next_version = version + 1
        return ModelVersion(version, self.schedule.valid_from(version),
                            self.schedule.valid_until(version), self.learner.posterior_mean(),
                            self.learner.counters.absorbed)

    def _absorb(self, index: int, sample: _Queued) -> None:
        self._through = index
        if not self.learning:
            return
        if sample.x is None:
            self.skipped_unusable += 1
            return
        self._track_target(sample.y)
        began = time.perf_counter()
        self.learner.absorb(sample.x, sample.y)
        if self.scheduler is not None:
            self.scheduler.poll()
        self.update_times_us.append((time.perf_counter() - began) * 1e6)
        self.absorbed += 1

    def _track_target(self, y: np.ndarray) -> None:
        self._targets += 1
        weight = 1.0 / min(self._targets, self.learner.config.residual_time_constant)
        self._target_mean_square += weight * (y * y - self._target_mean_square)

    @property
    def target_rms(self) -> np.ndarray:
        """Running RMS (n,) [N m] of the learning targets Y, averaged like the learner's residual
        RMS, so that residual_rms / target_rms is the relative online prediction error."""
        return np.sqrt(self._target_mean_square)
