"""What every bag of this package is: the rosbag2 (Jazzy) MCAP conventions, and the error of a
file or request that does not fit them."""

import os
from typing import Union

PROFILE = 'ros2'
MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING_MSG = 'ros2msg'
SCHEMA_ENCODING_IDL = 'ros2idl'

PathLike = Union[str, os.PathLike]


class BagError(Exception):
    """The file is not a readable bag, or a request does not fit the bag; the message says why."""
