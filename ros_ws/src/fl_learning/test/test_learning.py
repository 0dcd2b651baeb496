"""The learner beside the control path: which samples each model version has learned, when it is
used, and what it needs before it can be made (fl_learning.learning)."""

import numpy as np
import pytest

from fl_learning.fit_scheduler import FitScheduler
from fl_learning.gp import LearnerConfig, OnlineLearner
from fl_learning.learning import ScheduledLearner, VersionSchedule

N = 2


@pytest.mark.parametrize('period, delay', [(1, 1), (10, 10), (5, 3)])
def test_each_step_has_exactly_one_version(period, delay):
    schedule = VersionSchedule(period, delay)
    for step in range(200):
        version = schedule.version_at(step)
        assert schedule.valid_from(version) <= step < schedule.valid_until(version)
        # its samples all exist (sample i needs x_{i+1}) D steps before its first use
        assert schedule.samples_before(version) <= max(0, schedule.valid_from(version) - delay)
    assert schedule.valid_until(3) == schedule.valid_from(4)


@pytest.mark.parametrize('value', [0, -1, 1.5])
def test_a_schedule_needs_whole_steps(value):
    with pytest.raises(ValueError, match='integer >= 1'):
        VersionSchedule(value, 1)
    with pytest.raises(ValueError, match='integer >= 1'):
        VersionSchedule(1, value)


def learner(stride=1, in_order=True, period=10, **changes):
    online = OnlineLearner(N, np.ones(3 * N), LearnerConfig(first_fit_after=0, **changes))
    return ScheduledLearner(online, FitScheduler(online, 0), VersionSchedule(period, 5), stride,
                            in_order)


def sample(i):
    return np.full(3 * N, 0.01 * i), np.full(N, np.sin(0.01 * i))


def offer(scheduled, indices, unusable=()):
    """The versions made by offering ``indices`` in turn."""
    return [version for i in indices
            for version in scheduled.offer(i, *sample(i), usable=i not in unusable)]


def test_a_version_learns_its_samples_in_order_on_the_stride_as_they_arrive():
    scheduled = learner(stride=4)
    [first] = scheduled.ready()
    assert (first.index, first.valid_from, first.valid_until, first.samples_absorbed) == (0, 0, 15, 0)
    assert scheduled.ready() == []
    assert offer(scheduled, [0, 1, 2, 3]) == [] and scheduled.learner.counters.received == 1
    assert offer(scheduled, [8]) == []            # waits for 4
    [second] = offer(scheduled, [4], unusable=[4])
    assert (second.index, second.valid_from, second.valid_until, second.samples_absorbed) == (
        1, 15, 25, 2)                              # samples 0 and 8; 4 is unusable
    assert scheduled.skipped_unusable == 1 and scheduled.next_version == 2
    assert offer(scheduled, [8]) == []            # already learnt: ignored
    assert scheduled.learner.counters.received == 2


def test_versions_made_in_one_go_are_each_the_model_at_their_boundary():
    scheduled = learner(period=2)
    scheduled.ready()
    made = offer(scheduled, [0, 2, 3, 4, 5, 1])   # nothing after sample 0 before sample 1
    assert [v.index for v in made] == [1, 2, 3]
    assert [v.samples_absorbed for v in made] == [2, 4, 6]


def test_what_arrives_late_is_skipped_out_of_order():
    scheduled = learner(in_order=False)
    assert [v.index for v in scheduled.ready() + offer(scheduled, [0, 1, 5])] == [0]
    [version] = offer(scheduled, [9])
    assert (version.index, version.samples_absorbed) == (1, 4)
    offer(scheduled, [2])                          # too late: skipped
    assert scheduled.learner.counters.received == 4


def test_a_learner_started_late_needs_nothing_from_before_its_first_sample():
    scheduled = learner()
    made = offer(scheduled, [37, 38, 39])
    assert [v.index for v in made] == [0, 1, 2, 3, 4]
    assert [v.samples_absorbed for v in made] == [0, 0, 0, 0, 3]
    assert [v.index for v in offer(scheduled, range(40, 50))] == [5]


def test_paused_learning_and_reset_keep_the_versions_coming():
    scheduled = learner()
    scheduled.ready()
    scheduled.learning = False
    [paused] = offer(scheduled, range(10))
    assert paused.samples_absorbed == 0
    scheduled.learning = True
    [learnt] = offer(scheduled, range(10, 20))
    assert learnt.samples_absorbed == 10
    scheduled.reset()
    [forgotten] = offer(scheduled, range(20, 30))
    assert forgotten.samples_absorbed == 10      # the ten since the reset, nothing before


def test_a_sample_waited_for_that_was_passed_is_named():
    """In order on stride 4, samples 0 and 8 arrive: 4 never will (the source sends in order),
    and the learner says which; with 4 in between, or out of order, nothing is missed."""
    gap = learner(stride=4)
    offer(gap, [0, 8])
    assert gap.missed(8) == 4
    complete = learner(stride=4)
    offer(complete, [0, 4, 8])
    assert complete.missed(8) is None
    late = learner(stride=4, in_order=False)
    offer(late, [0, 8])
    assert late.missed(8) is None
