"""The realtime plant's step schedule: on the clock, overruns made up at a bounded speed."""

import pytest

from fl_sim.wall_schedule import WallSchedule

T = 0.001


def test_on_time_steps_start_on_the_clock():
    schedule = WallSchedule(10.0, T, 1.1)
    for k in range(1, 6):
        assert schedule.next_start(10.0 + (k - 0.6) * T) == pytest.approx(10.0 + k * T, abs=1e-12)
        assert not schedule.late


def test_an_overrun_is_made_up_at_catch_up_speed_and_not_at_once():
    """A step ends 10 periods late; the next ones take 0.2 T each: the lag of 10 T shrinks by
    T (1 - 1/1.1) a step, so the steps start 1/1.1 T apart until they are back on the clock."""
    schedule = WallSchedule(0.0, T, 1.1)
    start = schedule.next_start(11 * T)
    assert schedule.late and start == pytest.approx(11 * T)
    starts = [start]
    while schedule.lag > 0.0:
        starts.append(schedule.next_start(starts[-1] + 0.2 * T))
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert all(g == pytest.approx(T / 1.1, abs=1e-12) for g in gaps[:-1])
    assert len(gaps) == pytest.approx(10 * 11, abs=1)
    assert starts[-1] == pytest.approx(schedule.due, abs=1e-12)   # back on the clock


def test_a_wake_up_that_overshoots_does_not_slow_the_catching_up():
    """Each start 0.3 T after it was meant: the lag still shrinks by T (1 - 1/s) a step,
    measured against the schedule, so it is gone after as many steps as without the overshoot."""
    schedule = WallSchedule(0.0, T, 2.0)
    start = schedule.next_start(5 * T)
    steps = 0
    while schedule.lag > 0.0:
        start = schedule.next_start(start + 0.3 * T + 0.1 * T)
        steps += 1
    assert steps == pytest.approx(8, abs=1)


def test_speed_one_never_runs_ahead_and_bad_settings_are_refused():
    schedule = WallSchedule(0.0, T, 1.0)
    schedule.next_start(3 * T)
    assert schedule.next_start(3 * T + 0.1 * T) == pytest.approx(4 * T, abs=1e-12)   # lag kept
    with pytest.raises(ValueError, match='catch_up_speed'):
        WallSchedule(0.0, T, 0.5)
    with pytest.raises(ValueError, match='period'):
        WallSchedule(0.0, 0.0, 1.1)
