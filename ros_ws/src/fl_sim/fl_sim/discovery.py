"""The middleware profile the graph runs with, and how long discovery takes under it.

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` when a process creates its first participant;
``config/fastdds_profiles.xml`` (installed to ``share/fl_sim/config``) announces each participant
every :data:`ANNOUNCEMENT_PERIOD` s instead of Fast DDS's 3 s, so that two participants that
missed each other's first announcements meet within that period. A participant that runs with
Fast DDS's defaults (another shell, a stock install) is still met, at its own 3 s period.
"""

import os
from pathlib import Path

from ament_index_python.packages import get_package_share_directory

PROFILES_FILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: [s] leaseAnnouncement of config/fastdds_profiles.xml.
ANNOUNCEMENT_PERIOD = 0.5


def profiles_file() -> Path:
    """The installed ``fastdds_profiles.xml``."""
    return Path(get_package_share_directory('fl_sim')) / 'config' / 'fastdds_profiles.xml'


def use_project_profiles() -> None:
    """Have this process and the ones it starts use :func:`profiles_file`, unless the
    environment names a profile of its own. Call before the process's first ``rclpy.init``."""
    if not os.environ.get(PROFILES_FILE_VARIABLE):
        os.environ[PROFILES_FILE_VARIABLE] = str(profiles_file())
