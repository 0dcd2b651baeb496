"""When the realtime plant starts each step: on the wall clock, making up overruns gradually.

Step k is due at t_0 + kT. A step that ends after the next one was due leaves a lag
L = now − (t_0 + (k+1)T) > 0. Starting the next steps at once would make it up at the loop's own
speed, ahead of the planner, which runs at the wall clock's pace in its own process (its plans
would then come late in sim time). Instead the lag shrinks by a fixed share of a period per step::

    L_{k+1} = max(now − (t_0 + (k+1)T), L_k − T (1 − 1/s), 0)
    start of step k+1 = t_0 + (k+1)T + L_{k+1}

so the steps run at most s times as fast as the clock (``catch_up_speed``) while behind, and
exactly on it otherwise. The lag is measured against the schedule, not the last start: a
wake-up that overshoots delays one step, not the catching up.
"""


class WallSchedule:
    """The start times of the steps of period ``period`` [s] from ``start`` [s, monotonic].

    :param catch_up_speed: s ≥ 1, how much faster than the clock the steps run while behind.
    :raises ValueError: on a period ≤ 0 or a speed < 1.
    """

    def __init__(self, start: float, period: float, catch_up_speed: float) -> None:
        if not period > 0.0:
            raise ValueError(f'period must be > 0, got {period}')
        if not catch_up_speed >= 1.0:
            raise ValueError(f'catch_up_speed must be >= 1, got {catch_up_speed}')
        self.period = period
        self.due = start               # when the current step was due [s]
        self.lag = 0.0                 # the overrun still to make up [s]
        self.made_up = period * (1.0 - 1.0 / catch_up_speed)   # per step while behind [s]
        self.late = False              # the last step ended after the next one was due

    def next_start(self, now: float) -> float:
        """The step just ended at ``now``: when the next one starts [s] (≤ ``now``: at once).
        :attr:`late` says whether it ended after the next step was due."""
        self.due += self.period
        overrun = now - self.due
        self.late = overrun > 0.0
        self.lag = max(overrun, self.lag - self.made_up, 0.0)
        return self.due + self.lag
