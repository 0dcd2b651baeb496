"""QoS profiles of the graph's topics, chosen once for every node (see docs/architecture.md).

* ``LOOP``: the 1 kHz loop and its 200 Hz planner. Reliable, because in lockstep every message is a
  step of the experiment. Transient local, so that a subscriber matched a little after the first
  messages (discovery finishes endpoint by endpoint) still receives them from the writer's
  history instead of the loop waiting forever for a lost first sample. Depth 100 (0.1 s at
  1 kHz) absorbs scheduling hiccups of a 2-core machine without blocking the writer.
* ``MODEL``: the learner's model versions (fl_learning.learning), up to hundreds of kB each;
  reliable and transient local like ``LOOP`` (lockstep needs every version, a controller
  started later the newest); the learner keeps the last 10 (versions are used a period after
  they are sent), a lockstep reader ``LOOP``'s 100: a reader's history is shared by every
  writer of the topic, and another's burst must not push out the version it waits for.
* ``STATUS``: 10 Hz health and learner status; reliable, depth 10.
* ``LATCHED``: ``/robot_description``; transient local so late joiners get the URDF
  (the robot_state_publisher convention), depth 1.
* ``COMMAND_INPUT``: user input such as a new reference trajectory; reliable, volatile (matches
  volatile and transient-local publishers alike), depth 10.
"""

import copy

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LOOP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
MODEL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND_INPUT = STATUS


def newest_only(profile: QoSProfile) -> QoSProfile:
    """``profile`` with a history of one: a realtime subscriber of the 1 kHz path takes the newest
    message and never a backlog (what a late state or command is worth: nothing), as
    ros2_control's realtime publishers do."""
    newest = copy.copy(profile)
    newest.depth = 1
    return newest
