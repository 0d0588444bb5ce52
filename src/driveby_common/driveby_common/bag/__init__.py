"""
Drive recordings as rosbag2 bags (MCAP or sqlite3): names, CDR codec, reader, writer.

The modules, by what a reader looks for:

- :mod:`~driveby_common.bag.topics`: message types, topic names, frame ids, storages.
- :mod:`~driveby_common.bag.cdr`: the one CDR codec (vectorised encode and decode).
- :mod:`~driveby_common.bag.records`: the immutable records the reader returns.
- :mod:`~driveby_common.bag.index`: indexed MCAP reading (summary, chunk, message indexes).
- :mod:`~driveby_common.bag.recovery`: truncated MCAP files read chunk by chunk.
- :mod:`~driveby_common.bag.storage`: opening a bag, choosing the reading path.
- :mod:`~driveby_common.bag.reader`: :func:`read_drive`, :func:`iter_messages`,
  :func:`bag_info`.
- :mod:`~driveby_common.bag.writer`: :class:`DriveBagWriter`, :func:`record_passage`.

Time stamps are integer nanoseconds (``t_ns``, int64). Nothing here imports rclpy.
"""
from driveby_common.bag.cdr import (decode_messages, decode_string, DOUBLES_PER_MESSAGE,
                                    encode_clock, encode_imu, encode_odometry, encode_string,
                                    frame_id_of, IMU_ACCEL_COLUMNS, IMU_ACCEL_X_COLUMN,
                                    IMU_ACCEL_Z_COLUMN, imu_template, is_cdr,
                                    ODOM_CHAINAGE_COLUMN, ODOM_SPEED_COLUMN, odometry_template)
from driveby_common.bag.reader import bag_info, bag_topics, iter_messages, read_drive
from driveby_common.bag.records import BagInfo, DriveRecord, ImuStream, Recovery
from driveby_common.bag.topics import (BagTopic, CLOCK_TOPIC, CLOCK_TYPE, IMU_FRAME_ID,
                                       IMU_TOPIC, IMU_TYPE, imu_stream_topic,
                                       is_imu_stream_topic,
                                       ODOM_CHILD_FRAME_ID, ODOM_FRAME_ID, ODOM_TOPIC,
                                       ODOM_TYPE, SCENARIO_TOPIC, STORAGES, STRING_TYPE,
                                       TRUTH_IMU_TOPIC, TRUTH_ODOM_TOPIC)
from driveby_common.bag.writer import DriveBagWriter, record_passage

__all__ = [
    'BagInfo', 'BagTopic', 'CLOCK_TOPIC', 'CLOCK_TYPE', 'DOUBLES_PER_MESSAGE', 'DriveBagWriter',
    'DriveRecord', 'IMU_ACCEL_COLUMNS', 'IMU_ACCEL_X_COLUMN', 'IMU_ACCEL_Z_COLUMN', 'IMU_FRAME_ID',
    'IMU_TOPIC', 'IMU_TYPE', 'ImuStream', 'ODOM_CHAINAGE_COLUMN', 'ODOM_CHILD_FRAME_ID',
    'ODOM_FRAME_ID', 'ODOM_SPEED_COLUMN', 'ODOM_TOPIC', 'ODOM_TYPE', 'Recovery', 'SCENARIO_TOPIC',
    'STORAGES', 'STRING_TYPE', 'TRUTH_IMU_TOPIC', 'TRUTH_ODOM_TOPIC', 'bag_info', 'bag_topics',
    'decode_messages', 'decode_string', 'encode_clock', 'encode_imu', 'encode_odometry',
    'encode_string', 'frame_id_of', 'imu_stream_topic', 'imu_template', 'is_cdr',
    'is_imu_stream_topic', 'iter_messages', 'odometry_template', 'read_drive', 'record_passage'
]
