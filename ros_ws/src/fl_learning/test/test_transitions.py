"""A step as the drive reports it: whether its command was fresh, stale or the hold command, and
whether its sample would be the mismatch."""

import numpy as np

from fl_learning.transitions import HOLD, SATURATED, Applied


def step(command_stamp, saturated: bool = False) -> Applied:
    return Applied(5_000_000, command_stamp, saturated, *np.zeros((7, 7)))


def test_a_step_says_what_its_command_answered_and_why_its_sample_is_unusable():
    fresh, stale, held = step(5_000_000), step(3_000_000), step(None)
    assert (fresh.fresh, fresh.stale, fresh.unusable_reason) == (True, False, None)
    assert (stale.fresh, stale.stale, stale.unusable_reason) == (False, True, None)
    assert (held.fresh, held.stale, held.unusable_reason) == (False, False, HOLD)
    assert step(5_000_000, saturated=True).unusable_reason == SATURATED
    assert step(None, saturated=True).unusable_reason == HOLD
