"""rosbag2-compatible MCAP: schemas, QoS YAML, bag metadata, writer and reader (no rclpy needed).

See :mod:`circhyd_ros.bag.writer` for what is written and the durability guarantees, and
:mod:`circhyd_ros.bag.reader` for reading damaged files.
"""
from .reader import (BagDamagedError, BagFormatError, BagMessage, BagNotFoundError, BagReader, BagReadError,
                     ChannelInfo, ReadReport, SkippedChunk)
from .writer import (DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_INTERVAL, DEFAULT_QUEUE_SIZE, BagError, BagWriteError,
                     McapBagWriter, RecordingSummary, ThreadedBagWriter)

__all__ = ["BagDamagedError", "BagError", "BagFormatError",
           "BagMessage", "BagNotFoundError", "BagReadError", "BagReader",
           "BagWriteError", "ChannelInfo", "DEFAULT_CHUNK_SIZE", "DEFAULT_FLUSH_INTERVAL", "DEFAULT_QUEUE_SIZE",
           "McapBagWriter", "ReadReport", "RecordingSummary", "SkippedChunk", "ThreadedBagWriter"]
