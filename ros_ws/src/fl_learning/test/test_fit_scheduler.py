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


@pytest.mark.parametrize('late, detected', [(0, True), (30, False)])
def test_a_late_fit_rests_the_change_detector_through_its_catch_up(late, detected):
    """A fit applied at sample 90 (snapshot at 40) catches up on samples 40-89, among which 60-65
    jump: a fit on time (due at 90) arms the detector 10 samples after its snapshot and reads the
    jump as a change; one 30 samples late (due at 60, as a realtime fit whose worker took longer)
    rests 30 more and does not (in lockstep the fit's model would catch up on 20 samples)."""
    from fl_learning.gp import solve_fit
    config = LearnerConfig(sparse=SparseConfig(capacity=20), first_fit_after=40, refit_every=0,
                           fit_samples=40, window=200, change_ratio=2.0, change_time_constant=5.0,
                           change_samples=10)
    learner = OnlineLearner(2, np.ones(6), config)
    x, y = samples(2)
    y = y.copy()
    y[60:66] += 10.0
    for i in range(40):
        learner.absorb(x[i], y[i])
    problem = learner.fit_problem()
    outcome = solve_fit(problem)
    for i in range(40, 90):
        learner.absorb(x[i], y[i])
    changes = learner.counters.changes
    learner.apply_fit(outcome, late)
    for i in range(90, 106):   # the catch-up, three window samples per absorb: 40-87
        learner.absorb(x[i], y[i])
    assert (learner.counters.changes > changes) == detected
