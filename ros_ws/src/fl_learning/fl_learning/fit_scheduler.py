"""When a hyperparameter fit starts and when its result takes effect — deterministically.

A fit (:func:`fl_learning.gp.solve_fit`) takes seconds; it must never run inside the 1 kHz
prediction path. The learner says when one is due (:attr:`OnlineLearner.fit_due`, counted in
samples). The scheduler then snapshots the window, hands the problem to a worker, and applies the
result once the learner has been offered ``apply_delay`` further samples:

* ``blocking=True`` (lockstep, the in-process loop): if the worker is not done by then, wait
  for it. The result therefore takes effect at a fixed sample count whatever the machine's
  speed, and a run is reproducible;
* ``blocking=False`` (realtime): apply as soon as the worker is done, never wait; the learner
  is told how late that is (:meth:`OnlineLearner.apply_fit`).

Without an executor the fit runs synchronously when due and is held back until the same count,
so the in-process composition and the node graph change models at the same sample.

A fit costs seconds of CPU (``bench gp``); on a 2-core machine shared by the whole graph that is
taken from the loop, so ``max_fits`` bounds how many the schedule may start (0: no limit);
the fit that follows a detected change of the dynamics (:class:`~fl_learning.gp.LearnerConfig`
``change_ratio``) is not counted. A fit whose worker fails is reported (``last_error``), not
counted, and started again at the next poll.
"""

from concurrent.futures import Executor, Future
from typing import Optional

from fl_learning.gp import FitOutcome, OnlineLearner, solve_fit


class FitScheduler:
    """Runs the learner's fit schedule through an optional executor (thread or process pool)."""

    def __init__(self, learner: OnlineLearner, apply_delay: int,
                 executor: Optional[Executor] = None, blocking: bool = True,
                 max_fits: int = 0) -> None:
        if apply_delay < 0 or max_fits < 0:
            raise ValueError(f'apply_delay and max_fits must be >= 0, got {apply_delay}, {max_fits}')
        self.learner = learner
        self.apply_delay = apply_delay
        self.max_fits = max_fits
        self.started = 0
        self.executor = executor
        self.blocking = blocking
        self._future: Optional[Future] = None
        self._outcome: Optional[FitOutcome] = None
        self._apply_at = 0
        self._counted = False        # the fit in progress counts against max_fits
        self.last_error = ''

    @property
    def pending(self) -> bool:
        return self._future is not None or self._outcome is not None

    def reset(self) -> None:
        """Drop a fit in progress (after the learner was reset)."""
        if self._future is not None:
            self._future.cancel()
        self._future, self._outcome = None, None
        self.started = 0

    def poll(self) -> bool:
        """Start a due fit, apply a finished one when its time has come; True if one was applied.

        Call after every sample offered to the learner.
        """
        learner = self.learner
        if (not self.pending and learner.fit_due
                and (self.max_fits == 0 or self.started < self.max_fits
                     or learner.change_fit_due)):
            self._counted = not learner.change_fit_due
            self.started += self._counted
            problem = learner.fit_problem()
            self._apply_at = learner.counters.received + self.apply_delay
            if self.executor is None:
                self._outcome = solve_fit(problem)
            else:
                self._future = self.executor.submit(solve_fit, problem)
        if not self.pending:
            return False
        if self._future is not None:
            due = learner.counters.received >= self._apply_at
            if not (self._future.done() or (due and self.blocking)):
                return False
            future, self._future = self._future, None
            try:
                self._outcome = future.result()
            except Exception as error:  # a failed worker must not stop the controller
                self.last_error = f'hyperparameter fit failed: {error!r}'
                self.started -= self._counted   # due again, and tried again
                learner.abandon_fit()
                return False
        if self.blocking and learner.counters.received < self._apply_at:
            return False
        outcome, self._outcome = self._outcome, None
        learner.apply_fit(outcome, max(0, learner.counters.received - self._apply_at))
        return True
