"""Pairing of states with the command really applied (fl_learning.transitions)."""

import itertools

import numpy as np
import pytest

from fl_learning.transitions import PRUNE_EVERY, Applied, Command, State, TransitionPairer

T = 1_000_000


def parts(k: int, command_stamp, saturated=False):
    state = State(k * T, np.full(2, k), np.full(2, -k))
    return state, Command(k * T, np.full(2, 10.0 + k), np.full(2, 0.1 * k), np.full(2, 5.0 + k)), \
        Applied(k * T, command_stamp, saturated)


def feed(pairer, items):
    emitted = []
    for item in items:
        add = {State: pairer.add_state, Command: pairer.add_command, Applied: pairer.add_applied}
        emitted += add[type(item)](item)
    return emitted


@pytest.mark.parametrize('order', list(itertools.permutations(range(4))))
def test_a_transition_is_emitted_once_whatever_the_arrival_order(order):
    start, command, applied = parts(0, 0)
    end = State(T, np.ones(2), np.ones(2))
    items = [start, command, applied, end]
    emitted = feed(TransitionPairer(T, 100 * T), [items[i] for i in order])
    assert len(emitted) == 1
    transition = emitted[0]
    assert transition.usable and transition.command is command   # the command answering t = 0
    assert (transition.start, transition.end) == (start, end)


def test_the_command_really_applied_is_used_not_the_one_answering_the_state():
    pairer = TransitionPairer(T, 100 * T)
    _, old_command, _ = parts(3, 3 * T)
    state, _, _ = parts(4, None)
    late = Applied(4 * T, 3 * T, False)   # realtime: the drive still held the command of t_3
    emitted = feed(pairer, [old_command, state, late, State(5 * T, np.zeros(2), np.zeros(2))])
    assert [t.command for t in emitted] == [old_command]


@pytest.mark.parametrize('applied,reason', [
    (Applied(0, None, False), 'hold command (no controller command applied)'),
    (Applied(0, 0, True), 'torque saturated over the step'),
])
def test_hold_and_saturated_steps_give_unusable_transitions_with_the_reason(applied, reason):
    pairer = TransitionPairer(T, 100 * T)
    start, command, _ = parts(0, 0)
    emitted = feed(pairer, [start, command, applied, State(T, np.zeros(2), np.zeros(2))])
    assert [(t.usable, t.reason) for t in emitted] == [(False, reason)]
    assert pairer.dropped[reason] == 1


def test_parts_that_can_no_longer_pair_are_dropped_and_counted():
    """Every PRUNE_EVERY steps the parts beyond the horizon go, counted by reason."""
    pairer = TransitionPairer(T, 5 * T)
    feed(pairer, [State(0, np.zeros(2), np.zeros(2))])          # its successor never comes
    feed(pairer, [State(k * T, np.zeros(2), np.zeros(2)) for k in range(10, 12)])
    assert pairer.dropped['unpaired state'] == 0                # not yet looked at
    late = PRUNE_EVERY + 20
    feed(pairer, [State(late * T, np.zeros(2), np.zeros(2))])
    assert pairer.dropped['unpaired state'] == 3                # 0, 10 and 11; not the newest
