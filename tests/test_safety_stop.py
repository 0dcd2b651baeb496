"""The plant alone under a controller that drives the arm away (full torque on every joint,
answering each state): the safety monitor brakes the arm inside its limits, says why, holds it
at rest while time goes on, and releases it on ~/reset_safety."""

import numpy as np
import pytest
import yaml
from fl_msgs.msg import PlantStatus, TorqueCommand
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fl_learning import qos, topics
from fl_learning.robot_model import RobotModel
from fl_sim.description import iiwa7_urdf
from support import spin_until

pytestmark = pytest.mark.ros


def test_a_runaway_arm_is_braked_inside_its_limits_and_the_reason_reported(processes, ros_node,
                                                                          tmp_path):
    limits = RobotModel.from_urdf_string(iiwa7_urdf()).limits
    parameters = tmp_path / 'plant.yaml'
    parameters.write_text(yaml.safe_dump({'plant': {'ros__parameters': {
        'duration': 3.0, 'status_period': 0.01, 'command_timeout': 10.0}}}))
    plant = processes('fl_sim', 'plant', ['--ros-args', '--params-file', str(parameters)])
    states, status = [], []
    commands = ros_node.create_publisher(TorqueCommand, topics.TORQUE_COMMAND, qos.LOOP)

    def answer(state: JointState) -> None:   # full torque: nothing holds the arm back
        states.append(state)
        zero = [0.0] * len(state.name)
        commands.publish(TorqueCommand(header=state.header, name=state.name,
                                       effort=limits.effort.tolist(), effort_nominal=zero,
                                       compensation=zero, qdd_desired=zero))

    ros_node.create_subscription(JointState, topics.JOINT_STATES, answer, qos.LOOP)
    ros_node.create_subscription(PlantStatus, topics.PLANT_STATUS, status.append, qos.STATUS)
    assert spin_until(ros_node, lambda: status and status[-1].finished, 60.0), plant.log()

    stops = [s for s in status if s.safety_stop]
    assert stops, plant.log()
    reason = stops[0].safety_reason
    assert reason.startswith('safety stop at t = ') and 'limit' in reason
    assert reason in plant.log()
    q = np.array([s.position for s in states])
    qd = np.array([s.velocity for s in states])
    assert (q >= limits.position_lower).all() and (q <= limits.position_upper).all()
    stopped_at = float(reason.split('t = ')[1].split(' s')[0])
    braked = [k for k, s in enumerate(states)
              if s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 > stopped_at + 1e-6]
    assert len(braked) > 1000   # time went on, the arm held still
    np.testing.assert_array_equal(qd[braked], 0.0)
    np.testing.assert_array_equal(q[braked], np.broadcast_to(q[braked[0]], q[braked].shape))
    assert status[-1].steps_braked == len(braked) and status[-1].steps == len(states) - 1

    client = ros_node.create_client(Trigger, '/plant/reset_safety')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert spin_until(ros_node, future.done, 10.0)
    assert future.result().success and reason in future.result().message
    assert plant.alive(), plant.log()
