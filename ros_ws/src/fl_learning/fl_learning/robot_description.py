"""Where a node gets the robot's URDF: its ``robot_description`` parameter, else the latched topic."""

from typing import Optional

from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import String

from fl_learning import qos, topics
from fl_learning.event_loop import EventLoop
from fl_learning.node_runtime import ConfigurationError
from fl_learning.parameters import declare
from fl_learning.robot_model import RobotModel


def nominal_model(node: Node, timeout: float = 30.0) -> RobotModel:
    """The a priori model M̂, η̂ from the URDF in ``robot_description`` or on /robot_description.

    An empty parameter means: take the URDF the plant (or a robot driver) latches on
    ``/robot_description``, waiting up to ``timeout`` seconds for it.

    :raises ConfigurationError: if no URDF arrives or it is not a fixed-base serial arm.
    """
    urdf = declare(node, 'robot_description', '',
                   'URDF of the nominal model (empty: take /robot_description)')
    if not urdf:
        urdf = _wait_for_latched_urdf(node, timeout)
    try:
        return RobotModel.from_urdf_string(urdf)
    except ValueError as error:
        raise ConfigurationError(f'robot_description: {error}') from error


def _wait_for_latched_urdf(node: Node, timeout: float) -> str:
    received: list = []
    subscription = node.create_subscription(String, topics.ROBOT_DESCRIPTION,
                                            lambda msg: received.append(msg.data), qos.LATCHED)
    node.get_logger().info(f'waiting for {topics.ROBOT_DESCRIPTION} (latched)')
    loop = EventLoop(node)
    try:
        loop.spin_until(lambda: bool(received), timeout)
        stopped = not received and not loop.ok()
    finally:
        loop.destroy()
        node.destroy_subscription(subscription)
    if stopped:   # shut down, or asked to stop, while waiting
        raise ExternalShutdownException()
    urdf: Optional[str] = received[0] if received else None
    if urdf is None:
        raise ConfigurationError(f'no robot_description parameter and nothing on '
                                 f'{topics.ROBOT_DESCRIPTION} within {timeout:g} s')
    return urdf
