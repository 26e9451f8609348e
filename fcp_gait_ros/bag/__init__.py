"""Record, inspect, replay and recover ros2 MCAP bags without rosbag2 (docs/bags.md).

* :mod:`~fcp_gait_ros.bag.schema`   -- message definitions (ros2msg text) and RIHS01 hashes
* :mod:`~fcp_gait_ros.bag.qos`      -- QoS profiles in rosbag2's YAML form
* :mod:`~fcp_gait_ros.bag.writer`   -- :class:`BagWriter`
* :mod:`~fcp_gait_ros.bag.reader`   -- :class:`BagReader` (through ``mcap``), :func:`recover`
* :mod:`~fcp_gait_ros.bag.recorded` -- :class:`RecordedRun`: the run a bag holds, decoded once
  (for ``fcp-bag info``'s run summary, ``fcp-bag resim`` and ``fcp-report``)
* :mod:`~fcp_gait_ros.bag.recorder` -- :class:`Recorder` (an rclpy node)
* :mod:`~fcp_gait_ros.bag.player`   -- :class:`Player`
* :mod:`~fcp_gait_ros.bag.cli`      -- ``fcp-bag record|play|info|recover|resim``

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
           "UnsupportedBagError", "BagMessage", "BagReader", "recover", "Attachment",
           "BagWriter"]
