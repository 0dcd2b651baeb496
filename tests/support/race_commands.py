"""Race the controller: answer every /joint_states at once with a plausible TorqueCommand of the
same stamp (nominal gravity's order of magnitude: zero torques), from another process, until
SIGINT. A plant that took /fl/torque_command from every publisher would apply whichever came
first. Usage: python race_commands.py"""

import sys
from pathlib import Path

import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fl_learning import qos  # noqa: E402
from fl_msgs.msg import TorqueCommand  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from support.spinning import spin_until_interrupted  # noqa: E402

ZEROS = [0.0] * 7


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('racing_controller')
    publisher = node.create_publisher(TorqueCommand, '/fl/torque_command', qos.LOOP)

    def answer(state: JointState) -> None:
        publisher.publish(TorqueCommand(header=state.header, name=state.name, effort=ZEROS,
                                        effort_nominal=ZEROS, compensation=ZEROS,
                                        qdd_desired=ZEROS))

    node.create_subscription(JointState, '/joint_states', answer, qos.LOOP)
    spin_until_interrupted(node)


if __name__ == '__main__':
    main()
