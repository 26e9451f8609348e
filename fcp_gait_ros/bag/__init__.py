"""Record, inspect, replay and recover ros2 MCAP bags without rosbag2 (docs/bags.md).

:class:`BagWriter` (writer), :class:`BagReader` and :func:`recover` (reader) are here; the
run a bag holds is :mod:`~fcp_gait_ros.bag.recorded`, the CLI :mod:`~fcp_gait_ros.bag.cli`.
The rclpy-dependent modules (recorder, player) are not imported here.
"""
from fcp_gait_ros.bag.errors import (
                                     BagError,
                                     BagNotFoundError,
                                     BagOpenError,
                                     BagWriteError,
                                     CorruptBagError,
                                     MissingTypesError,
                                     NotMcapError,
                                     TruncatedBagError,
                                     UnknownTypeError,
                                     UnsupportedBagError,
)
from fcp_gait_ros.bag.reader import BagMessage, BagReader, recover
from fcp_gait_ros.bag.writer import Attachment, BagWriter

__all__ = ["BagError", "BagNotFoundError", "BagOpenError", "BagWriteError", "CorruptBagError",
           "MissingTypesError", "NotMcapError", "TruncatedBagError", "UnknownTypeError",
           "UnsupportedBagError", "BagMessage", "BagReader", "recover", "Attachment", "BagWriter"]
