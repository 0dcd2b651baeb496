"""The pipelined planner: closed loop on the double integrator, recovery, fallback, determinism."""

import re
from pathlib import Path

import numpy as np
import pytest
from fl_mpc.mpc import Mpc, MpcConfig, OsqpSettings
from fl_mpc.pipeline import PipelinedPlanner, PlanStatus
from fl_mpc.reference import SinusoidalReference, TrajectoryReference
from fl_mpc.simulation import run_on_double_integrator

PERIOD, HORIZON = 0.005, 20


def hold(q):
    """A reference holding configuration q at rest."""
    return TrajectoryReference(np.array([0.0, 1.0]), np.vstack([q, q]), np.zeros((2, q.size)))


def assert_valid_commands(commands, limits):
    for command in commands:
        assert np.isfinite(command.qdd).all() and np.isfinite(command.plan).all()
        assert (command.plan >= limits.qdd_min).all() and (command.plan <= limits.qdd_max).all()
        np.testing.assert_array_equal(command.qdd, command.plan[0])


def test_status_codes_are_those_of_the_acceleration_command_message():
    """PlanStatus equals the STATUS_* constants of fl_msgs/AccelerationCommand (its .msg source)."""
    source = Path(__file__).resolve().parents[2] / 'fl_msgs' / 'msg' / 'AccelerationCommand.msg'
    constants = dict(re.findall(r'^uint8 STATUS_(\w+)=(\d+)', source.read_text(), re.MULTILINE))
    assert {name: int(value) for name, value in constants.items()} == \
        {status.name: status.value for status in PlanStatus}


def test_tracks_the_paper_task_on_the_double_integrator(iiwa_limits):
    """1 kHz exact double integrator, MPC at 200 Hz pipelined: RMS ≤ 1e-4 rad after 1 s."""
    reference = SinusoidalReference.paper_task()
    planner = PipelinedPlanner(Mpc(iiwa_limits), reference.preview)
    run = run_on_double_integrator(planner, reference.initial, np.zeros(7), duration=4.0)
    after = run.t >= 1.0
    error = run.q[after] - reference.preview(run.t[after])[0]
    assert np.sqrt(np.mean(error**2)) <= 1e-4
    assert all(c.status == PlanStatus.SOLVED for c in run.commands)
    assert_valid_commands(run.commands, iiwa_limits)
    assert [c.valid_from for c in run.commands[:2]] == pytest.approx([PERIOD, 2 * PERIOD])


def test_a_preview_given_per_call_equals_the_planner_s_own(iiwa_limits):
    reference = SinusoidalReference.paper_task()
    own = PipelinedPlanner(Mpc(iiwa_limits), reference.preview)
    per_call = PipelinedPlanner(Mpc(iiwa_limits))
    with pytest.raises(ValueError, match='no reference preview'):
        per_call.plan(0.0, reference.initial, np.zeros(7))
    for k in range(5):
        a = own.plan(k * PERIOD, reference.initial, np.zeros(7))
        b = per_call.plan(k * PERIOD, reference.initial, np.zeros(7), reference.preview)
        assert a.plan.tobytes() == b.plan.tobytes()


def test_first_command_is_planned_from_the_predicted_state(iiwa_limits):
    """The first plan applies from t_0 + T, starting from x₀ propagated under zero input."""
    reference = SinusoidalReference.paper_task()
    mpc = Mpc(iiwa_limits)
    planner = PipelinedPlanner(mpc, reference.preview)
    qd0 = np.full(7, 0.1)
    command = planner.plan(0.0, reference.initial, qd0)
    direct = Mpc(iiwa_limits).solve(reference.initial + PERIOD * qd0, qd0, np.zeros(7),
                                    *reference.preview(PERIOD + PERIOD * np.arange(1, HORIZON + 1)))
    np.testing.assert_array_equal(command.plan, direct.qdd)
    assert command.valid_from == PERIOD


def test_a_call_after_skipped_ticks_starts_from_the_row_the_controller_applies(iiwa_limits):
    """Realtime skips ticks: planned at t_0, next at t_0 + 3T. Over [3T, 4T) a controller without a
    newer plan applies the first plan's row 2 (the plan is a function of time), so the new plan
    starts from x_3 advanced under that row; a fallback advances the old plan three periods."""
    reference = SinusoidalReference.paper_task()
    planner = PipelinedPlanner(Mpc(iiwa_limits), reference.preview)
    q0, qd0 = reference.initial, np.zeros(7)
    first = planner.plan(0.0, q0, qd0)
    q3, qd3 = q0 + 0.01, np.full(7, 0.2)
    command = planner.plan(3 * PERIOD, q3, qd3)
    row = first.plan[2]
    direct = Mpc(iiwa_limits)
    direct.solve(q0 + PERIOD * qd0, qd0, np.zeros(7),
                 *reference.preview(PERIOD + PERIOD * np.arange(1, HORIZON + 1)))   # warm start
    expected = direct.solve(q3 + PERIOD * qd3 + 0.5 * PERIOD ** 2 * row, qd3 + PERIOD * row, row,
                            *reference.preview(4 * PERIOD + PERIOD * np.arange(1, HORIZON + 1)))
    solved = expected.solved
    assert solved.sum() >= 3
    np.testing.assert_allclose(command.plan[:, solved], expected.qdd[:, solved], rtol=0,
                               atol=1e-12)
    np.testing.assert_array_equal(command.plan[:-3, ~solved], first.plan[3:, ~solved])
    assert command.valid_from == 4 * PERIOD

    late = PipelinedPlanner(Mpc(iiwa_limits), reference.preview)
    late.plan(0.0, q0, qd0)
    fallback = late.plan(3 * PERIOD, q3, qd3, deadline_ns=0)
    joints = fallback.joint_status == PlanStatus.FALLBACK
    assert joints.any()
    np.testing.assert_array_equal(fallback.plan[:-3, joints], first.plan[3:, joints])
    np.testing.assert_array_equal(fallback.plan[-3:, joints], 0.0)


def test_a_lead_of_two_periods_plans_from_the_state_advanced_under_both_committed_rows(
        iiwa_limits):
    """lead 2 (realtime): the plan made at t_j starts at t_j + 2T, from x_j advanced under the
    rows committed for [t_j, t_j + 2T): zeros at first, then the previous lead's second row and
    the previous plan's first."""
    reference = SinusoidalReference.paper_task()
    planner = PipelinedPlanner(Mpc(iiwa_limits), reference.preview, lead=2)
    direct = Mpc(iiwa_limits)
    q0, qd0 = reference.initial, np.full(7, 0.05)
    first = planner.plan(0.0, q0, qd0)
    assert first.valid_from == pytest.approx(2 * PERIOD)
    q, qd = q0 + 2 * PERIOD * qd0, qd0
    expected = direct.solve(q, qd, np.zeros(7),
                            *reference.preview(2 * PERIOD + PERIOD * np.arange(1, HORIZON + 1)))
    np.testing.assert_allclose(first.plan, expected.qdd, rtol=0, atol=1e-9)   # round-off of x̂
    np.testing.assert_array_equal(planner.committed, np.zeros((2, 7)))

    q1, qd1 = q0 + PERIOD * qd0, qd0
    second = planner.plan(PERIOD, q1, qd1)
    row = first.plan[0]
    q, qd = q1 + PERIOD * qd1, qd1   # [T, 2T): the first call's zero
    q, qd = q + PERIOD * qd + 0.5 * PERIOD ** 2 * row, qd + PERIOD * row   # [2T, 3T)
    expected = direct.solve(q, qd, row,
                            *reference.preview(3 * PERIOD + PERIOD * np.arange(1, HORIZON + 1)))
    solved = expected.solved
    np.testing.assert_allclose(second.plan[:, solved], expected.qdd[:, solved], rtol=0,
                               atol=1e-9)
    np.testing.assert_array_equal(planner.committed, np.vstack([np.zeros(7), row]))
    with pytest.raises(ValueError, match='lead'):
        PipelinedPlanner(Mpc(iiwa_limits), reference.preview, lead=0)


def test_recovers_from_a_start_outside_the_state_bounds(iiwa_limits):
    """Positions beyond the upper bound and moving outwards, joints 1 and 3 faster than their
    velocity bound: a valid input every period, the state brought back inside the bounds and
    kept there, and the reference reached."""
    lim = iiwa_limits
    q0 = lim.q_max + np.array([0.05, 0.02, 0.0, 0.05, 0.0, 0.02, 0.01])
    qd0 = np.where(np.isin(np.arange(7), [0, 2]), 1.1 * lim.qd_max, 0.2)
    target = lim.q_max - 0.1
    planner = PipelinedPlanner(Mpc(lim), hold(target).preview)
    run = run_on_double_integrator(planner, q0, qd0, duration=2.0)
    assert_valid_commands(run.commands, lim)
    statuses = [c.status for c in run.commands]
    assert statuses.count(PlanStatus.SOLVED) > 0.8 * len(statuses)
    assert PlanStatus.FAILED not in statuses[1:]
    tolerance = 1e-6
    inside = ((run.q >= lim.q_min - tolerance) & (run.q <= lim.q_max + tolerance)
              & (run.qd >= lim.qd_min - tolerance) & (run.qd <= lim.qd_max + tolerance)).all(axis=1)
    assert not inside[0]
    first = int(np.argmax(inside))
    assert inside[first:].all() and run.t[first] < 0.5
    np.testing.assert_allclose(run.q[-1], target, atol=1e-6)


def test_iteration_limit_falls_back_to_the_shifted_plan_then_fails(iiwa_limits):
    """max_iter = 1 and no certified active sets: OSQP cannot finish a constrained QP."""
    config = MpcConfig(certified_active_sets=False, solver=OsqpSettings(max_iter=1, cold_max_iter=1))
    targets = {'q': np.zeros(7)}
    planner = PipelinedPlanner(Mpc(iiwa_limits, config),
                               lambda times: hold(targets['q']).preview(times))
    q, qd = np.zeros(7), np.zeros(7)
    targets['q'] = np.full(7, 1e-3)  # close: the unconstrained optimum is feasible
    first = planner.plan(0.0, q, qd)
    assert first.status == PlanStatus.SOLVED and first.iterations == 0
    targets['q'] = np.full(7, 1.0)  # far: the inputs saturate, OSQP is needed and stops at 1
    previous = first
    for k in range(1, HORIZON):  # the plan's steps 1 … N-1 remain after step 0 was applied
        command = planner.plan(k * PERIOD, q, qd)
        assert command.status == PlanStatus.FALLBACK and command.iterations == 7
        np.testing.assert_array_equal(command.plan[:-1], previous.plan[1:])
        np.testing.assert_array_equal(command.plan[-1], 0.0)
        np.testing.assert_array_equal(command.qdd, previous.plan[1])
        previous = command
    assert np.array_equal(first.plan[-1], previous.plan[0]) and first.plan[-1].any()
    command = planner.plan(HORIZON * PERIOD, q, qd)
    assert command.status == PlanStatus.FAILED
    np.testing.assert_array_equal(command.qdd, 0.0)
    assert (command.joint_status == PlanStatus.FAILED).all()


def test_a_passed_deadline_falls_back_and_the_next_solve_goes_on(iiwa_limits):
    """A realtime time budget: with the deadline already passed no ADMM iteration runs, the
    joints that need one fall back to the shifted plan, the ones the unconstrained optimum
    solves do not; the next solve without a deadline solves them all."""
    config = MpcConfig(certified_active_sets=False)
    targets = {'q': np.full(7, 1e-3)}
    planner = PipelinedPlanner(Mpc(iiwa_limits, config),
                               lambda times: hold(targets['q']).preview(times))
    q, qd = np.zeros(7), np.zeros(7)
    first = planner.plan(0.0, q, qd, deadline_ns=0)
    assert first.status == PlanStatus.SOLVED and first.iterations == 0
    targets['q'] = np.where(np.arange(7) < 3, 1.0, 1e-3)   # joints 1-3 saturate: OSQP needed
    late = planner.plan(PERIOD, q, qd, deadline_ns=0)
    assert late.iterations == 0
    np.testing.assert_array_equal(late.joint_status,
                                  [PlanStatus.FALLBACK] * 3 + [PlanStatus.SOLVED] * 4)
    np.testing.assert_array_equal(late.plan[:-1, :3], first.plan[1:, :3])
    on_time = planner.plan(2 * PERIOD, q, qd)
    assert on_time.status == PlanStatus.SOLVED and on_time.iterations > 0


def closed_loop_commands(limits):
    lim = limits
    reference = SinusoidalReference(lim.q_max - 0.05, np.full(7, -0.3), np.full(7, 0.5))
    planner = PipelinedPlanner(Mpc(lim), reference.preview)
    run = run_on_double_integrator(planner, lim.q_max + 0.02, 0.5 * lim.qd_max, duration=0.5)
    return planner, run


def test_identical_runs_give_bit_identical_commands(iiwa_limits):
    planner, first = closed_loop_commands(iiwa_limits)
    _, second = closed_loop_commands(iiwa_limits)
    assert any(c.iterations > 0 for c in first.commands)  # OSQP took part
    for a, b in zip(first.commands, second.commands):
        assert (a.valid_from, a.status, a.iterations) == (b.valid_from, b.status, b.iterations)
        assert a.qdd.tobytes() == b.qdd.tobytes() and a.plan.tobytes() == b.plan.tobytes()
        assert a.joint_status.tobytes() == b.joint_status.tobytes()
    np.testing.assert_array_equal(first.q, second.q)
    # reset() returns to the initial state: the same run again gives the same commands.
    planner.reset()
    third = run_on_double_integrator(planner, iiwa_limits.q_max + 0.02, 0.5 * iiwa_limits.qd_max,
                                     duration=0.5)
    assert all(a.plan.tobytes() == c.plan.tobytes() for a, c in zip(first.commands, third.commands))


def test_bad_input_is_refused_and_changes_nothing(iiwa_limits):
    reference = SinusoidalReference.paper_task()
    clean = PipelinedPlanner(Mpc(iiwa_limits), reference.preview)
    probed = PipelinedPlanner(Mpc(iiwa_limits), reference.preview)
    q0, qd0 = reference.initial, np.zeros(7)
    for bad in (lambda: probed.plan(0.0, np.full(7, np.nan), qd0),
                lambda: probed.plan(0.0, q0[:6], qd0),
                lambda: probed.plan(float('inf'), q0, qd0)):
        with pytest.raises(ValueError):
            bad()
    a, b = clean.plan(0.0, q0, qd0), probed.plan(0.0, q0, qd0)
    assert a.plan.tobytes() == b.plan.tobytes()
    with pytest.raises(ValueError, match='increase'):
        probed.plan(0.0, q0, qd0)
    broken = PipelinedPlanner(Mpc(iiwa_limits), lambda times: (np.zeros((3, 7)), np.zeros((3, 7))))
    with pytest.raises(ValueError, match='shape'):
        broken.plan(0.0, q0, qd0)
    with pytest.raises(ValueError, match='qd_ref'):
        from fl_mpc.qp import MpcWeights
        Mpc(iiwa_limits, MpcConfig(weights=MpcWeights(velocity=1.0))).solve(
            q0, qd0, qd0, np.zeros((HORIZON, 7)))
