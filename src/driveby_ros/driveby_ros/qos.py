"""
The QoS profiles of the drive-by graph, in one place.

The drive topics (IMU, odometry, clock) are RELIABLE, KEEP_LAST with a depth of a few
seconds of data, so that a subscriber that lags briefly loses nothing; results and the
scenario are latched (TRANSIENT_LOCAL, depth 1) so that a late subscriber still gets the
last one. ``main()`` of each node picks the profile and passes it in (ros2/demos pattern).
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def drive_qos(depth: int) -> QoSProfile:
    """Return the QoS of the drive topics: RELIABLE, KEEP_LAST ``depth``."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


def latched_qos() -> QoSProfile:
    """Return the QoS of results and the scenario: RELIABLE, TRANSIENT_LOCAL, depth 1."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
