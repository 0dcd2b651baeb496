"""Faults with real processes: a controller killed mid-run in realtime leaves the arm on the
plant's safe hold, and a controller started in its place takes control again."""

import signal

import pytest
from fl_msgs.msg import PlantStatus

from fl_learning import qos, topics
from fl_sim.graph import GraphOptions, node_parameters, write_params_file
from fl_sim.processes import NodeProcess
from support import spin_until
from support.tasks import gentle_task

pytestmark = pytest.mark.ros


def test_a_controller_killed_in_realtime_is_held_for_and_a_new_one_takes_over(processes, ros_node,
                                                                              tmp_path):
    """One process per node, nominal FL, a run without end: the controller is killed with
    SIGKILL after 1 s of stepping; within max_command_age (10 ms) the plant applies the safe hold
    command, says so and counts the held steps; a new controller started with the same
    parameters answers the states again and the plant applies its commands and says so.
    What follows is not bounded yet: the reference went on during the hold, and the MPC catches
    up with its full acceleration (in a trial the arm passed joint 1's velocity limit 30 ms after
    the takeover and the safety monitor braked it), so the test asserts that the plant then either
    steps on the new controller's commands or has braked the arm for safety."""
    options = GraphOptions(duration=0.0, mode='realtime', gp='none', progress=False,
                           parameters={'reference': gentle_task(), 'plant': {'autostart': True}})
    params = write_params_file(tmp_path / 'params.yaml', node_parameters(options))
    arguments = ['--ros-args', '--params-file', str(params)]
    status = []
    ros_node.create_subscription(PlantStatus, topics.PLANT_STATUS, status.append, qos.STATUS)
    for package, executable in (('fl_mpc', 'mpc'), ('fl_mpc', 'reference')):
        processes(package, executable, arguments)
    controller = processes('fl_learning', 'controller', arguments)
    plant = processes('fl_sim', 'plant', arguments)
    assert plant.wait_for_log('stepping (realtime)', 60.0), plant.log()

    def stepped(seconds: float):
        return lambda: status and status[-1].steps >= seconds * 1000
    assert spin_until(ros_node, stepped(1.0), 30.0), plant.log()
    before = status[-1]
    assert before.steps_held == 0 and not before.safety_stop, plant.log()

    controller.popen.send_signal(signal.SIGKILL)
    controller.popen.wait(10.0)
    killed_at = status[-1].steps
    assert spin_until(ros_node, lambda: status[-1].holding and status[-1].steps_held > 100,
                      30.0), plant.log()
    assert 'applying the safe hold command' in plant.log()
    assert status[-1].steps_held <= status[-1].steps - killed_at + 20   # held since the kill

    replacement = NodeProcess('fl_learning', 'controller', tmp_path / 'controller-2.log',
                              arguments).start()
    try:
        assert spin_until(ros_node, lambda: not status[-1].holding or status[-1].safety_stop,
                          60.0), plant.log()
        assert plant.wait_for_log('torque commands resumed', 10.0), plant.log()
        steps, held = status[-1].steps, status[-1].steps_held
        assert spin_until(ros_node, lambda: status[-1].steps >= steps + 500, 30.0), plant.log()
        after = status[-1]
        assert after.safety_stop or (not after.holding and after.steps_held <= held + 10), \
            plant.log()
        assert plant.alive(), plant.log()
    finally:
        replacement.stop(timeout=5.0)
