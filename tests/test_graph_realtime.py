"""The graph on the wall clock (realtime mode): the plant holds rather than apply a stale command,
and each learning sample is made of the states /joint_states carried and the command the plant
really applied (the plant's report of the step, fl_msgs/AppliedCommand)."""

import pytest

from fl_sim.bag import read_info
from fl_sim.graph import GraphOptions, run_graph
from support.bags import messages, stamp
from support.tasks import gentle_task

pytestmark = pytest.mark.ros

SECONDS = 2.0
STEPS = 2000


def test_realtime_plant_holds_instead_of_applying_a_stale_command(tmp_path):
    """max_command_age 0 and no wait for the answer (command_deadline 0): a command can answer
    only an earlier state, never the current one, so every step but the first (the clock starts
    once x_0 is answered) runs on the safe hold command, is counted as held, recorded as such,
    and the log says so."""
    result = run_graph(GraphOptions(duration=1.0, mode='realtime', gp='none',
                                    record=tmp_path / 'rt.mcap', run_dir=tmp_path / 'rt',
                                    progress=False, parameters={'reference': gentle_task(),
                                                                'plant': {'max_command_age': 0.0,
                                                                          'command_deadline': 0.0}}))
    assert result.exit_code == 0, result.message
    applied = messages(result.bag, '/fl_sim/applied_command')['/fl_sim/applied_command']
    assert read_info(result.bag).recorder_statistics()['/fl_sim/applied_command'].dropped == 0
    assert len(applied) == result.plant_status.steps == 1000
    assert applied[0].fresh and not applied[0].hold
    assert all(a.hold and not a.fresh for a in applied[1:])
    assert result.plant_status.steps_held == 999
    log = next(path for label, path in result.logs.items() if 'plant' in label.split('+'))
    assert 'applying the safe hold command' in log.read_text()


@pytest.mark.parametrize('layout', ['separate', 'driver'])
def test_realtime_pairs_each_transition_with_the_command_really_applied(tmp_path, layout):
    # The plant's report is the subject, whatever f is: nominal FL (gp none) keeps the controller's
    # share of the 2 cores small. On 2 loaded cores most commands are late; on the paper's task
    # late commands saturated the drive in up to two thirds of the steps, and a saturated step
    # gives no usable sample (one suite run in four had none). With a tenth of the paper's
    # amplitudes, 5 trial runs had 442 to 781 usable samples checked. The plant applies commands
    # however late (max_command_age 1 s): here the report is the subject, not the hold; and
    # without the safety monitor, which commands that late can trip (a wrist joint 0.4 % over
    # its velocity limit after 1.1 s, one run in two). Unpinned, at the default policy: the
    # real-time priorities are test_graph_scheduling's subject, and beside another test's graph
    # a FIFO MPC of the separate layout once did not stop within 10 s of SIGINT (1 of 9 loaded
    # runs; its stack in the EventsExecutor's spin_once; not seen alone in 7).
    result = run_graph(GraphOptions(duration=SECONDS, mode='realtime', gp='none', layout=layout,
                                    record=tmp_path / 'rt.mcap', run_dir=tmp_path / 'rt',
                                    progress=False, pin=False,
                                    parameters={'reference': gentle_task(),
                                                'plant': {'max_command_age': 1.0,
                                                          'safety_monitor': False}}))
    assert result.exit_code == 0, result.message
    assert result.wall_time >= SECONDS
    got = messages(result.bag, '/joint_states', '/fl/samples', '/fl/torque_command',
                   '/fl_sim/applied_command')
    # On 2 loaded cores the recorder may fall behind the 1 kHz wall clock: drops are counted.
    dropped = read_info(result.bag).recorder_statistics()['/joint_states'].dropped
    assert len(got['/joint_states']) + dropped == STEPS + 1
    commands = {stamp(c): c for c in got['/fl/torque_command']}
    applied = {stamp(a): a for a in got['/fl_sim/applied_command']}
    paired = [(s, applied[stamp(s)]) for s in got['/fl/samples'] if s.usable and stamp(s) in applied]
    paired = [(s, commands.get(a.command_stamp.sec * 10**9 + a.command_stamp.nanosec))
              for s, a in paired]
    checked = [(s, c) for s, c in paired if c is not None]
    print(f'{len(checked)} of {len(got["/fl/samples"])} samples checked; unusable: '
          f'{sorted({s.unusable_reason for s in got["/fl/samples"] if not s.usable})}')
    assert checked   # how many depends on the load
    states = {stamp(j): j for j in got['/joint_states']}
    for sample, command in checked:
        assert list(sample.qdd_desired) == list(command.qdd_desired)
        assert list(sample.compensation) == list(command.compensation)
        if stamp(sample) in states:   # the state the step started from, as measured
            assert list(sample.q) == list(states[stamp(sample)].position)
