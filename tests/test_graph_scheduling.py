"""Which of fl_graph's processes get a real-time priority, a niceness and which CPUs."""

from fl_sim.graph import (LAYOUTS, LEARNER_NICENESS, MPC_PRIORITY, REALTIME_LOOP_PRIORITY,
                          process_cpus, process_niceness, process_priority)
from fl_sim.processes import realtime_permitted


def test_lockstep_runs_nothing_at_a_real_time_priority():
    groups = {group for layout in LAYOUTS.values() for group in layout}
    assert {process_priority(group, 'lockstep') for group in groups} == {None}


def test_realtime_puts_the_loop_above_the_mpc_and_the_learner_at_the_default_policy():
    assert process_priority(LAYOUTS['loop'][0], 'realtime') == REALTIME_LOOP_PRIORITY
    assert process_priority(('mpc',), 'realtime') == MPC_PRIORITY < REALTIME_LOOP_PRIORITY
    assert process_priority(('learner',), 'realtime') is None


def test_the_learner_yields_to_the_mpc_in_lockstep():
    assert process_niceness(('learner',), 'lockstep') == LEARNER_NICENESS
    assert process_niceness(('mpc',), 'lockstep') is None
    expected = LEARNER_NICENESS if realtime_permitted() else None
    assert process_niceness(('learner',), 'realtime') == expected


def test_the_loop_and_the_learning_get_cpus_of_their_own():
    assert process_cpus(LAYOUTS['loop'][0], 2) == {0}
    assert process_cpus(('learner',), 4) == process_cpus(('mpc',), 4) == {1, 2, 3}
    assert process_cpus(('learner',), 1) is None
