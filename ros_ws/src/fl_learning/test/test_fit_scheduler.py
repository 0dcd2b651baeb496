"""Deterministic fit schedule (fl_learning.fit_scheduler): results take effect at a fixed sample
count whether the fit runs synchronously, in a thread or in a worker process."""

from concurrent.futures import Executor, Future, ThreadPoolExecutor

import numpy as np
import pytest

from fl_learning.fit_scheduler import FitScheduler
from fl_learning.fit_worker import FitWorker
from fl_learning.gp import LearnerConfig, OnlineLearner, SparseConfig

SAMPLES = 120
APPLY_DELAY = 30


def samples(seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (SAMPLES, 6))
    return x, np.column_stack([np.sin(x @ rng.normal(size=6)), np.cos(x[:, 0])])


def schedule(executor):
    """Offer the samples; the sample counts at which a fit was applied, and the final model's
    predictions."""
    config = LearnerConfig(sparse=SparseConfig(capacity=20), first_fit_after=40, refit_every=0,
                           fit_samples=40, window=60)
    learner = OnlineLearner(2, np.ones(6), config)
    scheduler = FitScheduler(learner, APPLY_DELAY, executor, blocking=True)
    applied = []
    x, y = samples()
    for i in range(SAMPLES):
        learner.absorb(x[i], y[i])
        if scheduler.poll():
            applied.append(learner.counters.received)
    return applied, learner.predict_batch(x[:10])


@pytest.mark.parametrize('make', [lambda: ThreadPoolExecutor(1), FitWorker])
def test_a_fit_takes_effect_at_the_same_sample_and_gives_the_same_model_in_any_executor(make):
    reference_applied, reference = schedule(None)
    assert reference_applied == [40 + APPLY_DELAY]
    with make() as executor:
        applied, predictions = schedule(executor)
    assert applied == reference_applied
    np.testing.assert_array_equal(predictions, reference)


def test_max_fits_bounds_the_fits_started():
    config = LearnerConfig(sparse=SparseConfig(capacity=20), first_fit_after=20, refit_every=20,
                           fit_samples=20, window=40)
    learner = OnlineLearner(2, np.ones(6), config)
    scheduler = FitScheduler(learner, 0, None, blocking=True, max_fits=2)
    x, y = samples(1)
    for i in range(SAMPLES):
        learner.absorb(x[i], y[i])
        scheduler.poll()
    assert scheduler.started == 2 and learner.counters.fits == 2


class FailingFits(Executor):
    """Fails the fits it is told to, by number (0: the first), runs the others synchronously."""

    def __init__(self, failing):
        self.failing, self.submitted = set(failing), 0

    def submit(self, fn, *args):
        future = Future()
        if self.submitted in self.failing:
            future.set_exception(RuntimeError('worker died'))
        else:
            future.set_result(fn(*args))
        self.submitted += 1
        return future


def change_schedule(executor, max_fits):
    """A target step at sample 80 (10x the targets' scale) after a scheduled fit at 20."""
    config = LearnerConfig(sparse=SparseConfig(capacity=20), first_fit_after=20, refit_every=0,
                           fit_samples=20, window=60, change_time_constant=2.0, change_samples=20)
    learner = OnlineLearner(2, np.ones(6), config)
    scheduler = FitScheduler(learner, 0, executor, blocking=True, max_fits=max_fits)
    x, y = samples(1)
    y[80:] += 10.0
    applied = []
    for i in range(SAMPLES):
        learner.absorb(x[i], y[i])
        if scheduler.poll():
            applied.append(learner.counters.received)
    return learner, scheduler, applied


@pytest.mark.parametrize('failing', [[0], [1]], ids=['scheduled fit', 'change fit'])
def test_a_failed_fit_is_reported_and_tried_again_at_the_next_sample(failing):
    _, _, reference = change_schedule(FailingFits([]), max_fits=1)
    learner, scheduler, applied = change_schedule(FailingFits(failing), max_fits=1)
    assert 'worker died' in scheduler.last_error
    assert scheduler.started == 1 and learner.counters.fits == 2
    retried = failing[0]
    assert applied[retried] == reference[retried] + 1 and len(applied) == len(reference) == 2


def test_a_detected_change_is_fitted_beyond_max_fits():
    learner, scheduler, _ = change_schedule(None, max_fits=1)
    assert learner.counters.changes == 1
    assert scheduler.started == 1 and learner.counters.fits == 2
