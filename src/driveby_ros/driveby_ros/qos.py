"""
The QoS profiles of the drive-by graph, in one place.

The drive topics (IMU, odometry, clock) are written RELIABLE, KEEP_LAST with a depth of a
few seconds of data (:func:`drive_qos`). How they are read depends on whether the source
can wait for its readers (:func:`input_qos`):

- *back-pressure* (the simulator, ``play``: the graph controls the pace): RELIABLE,
  KEEP_ALL readers. A KEEP_ALL reader's history is bounded by Fast DDS's resource limits
  (:data:`KEEP_ALL_LIMIT` messages); once it holds that many messages its application has
  not taken, it stops acknowledging new ones (they are repaired later, not dropped), so a
  writer that keeps at most a window unacknowledged (:class:`driveby_ros.pacing.AckGate`)
  waits for the application, not only for the reader's DDS layer. A KEEP_LAST reader
  acknowledges a message as soon as it is queued and then overwrites it when the
  application lags by more than its depth: the writer never learns of the loss.
- *a source that cannot wait* (a real vehicle's driver): RELIABLE, KEEP_LAST readers whose
  depth holds the seconds the node may lag; what is lost beyond them is measured
  downstream (gaps) and reported.

Results and the scenario are latched (TRANSIENT_LOCAL, depth 1, :func:`latched_qos`) so
that a late subscriber still gets the last one. ``main()`` of each node picks the profiles
and passes them in (ros2/demos pattern).
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

KEEP_ALL_LIMIT = 5000
"""Most messages a KEEP_ALL reader holds before it stops acknowledging (Fast DDS's default
``resource_limits.max_samples``, which rmw_fastrtps leaves in place for KEEP_ALL)."""


def drive_qos(depth: int) -> QoSProfile:
    """
    Return the QoS of the drive topics' writers (and lossy readers): RELIABLE, KEEP_LAST.

    Parameters
    ----------
    depth : int
        History depth, messages (>= 1).

    Returns
    -------
    rclpy.qos.QoSProfile

    """
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


def input_qos(depth: int, *, backpressure: bool) -> QoSProfile:
    """
    Return the QoS of a node's drive-topic readers.

    Parameters
    ----------
    depth : int
        History depth of a KEEP_LAST reader (``backpressure`` False), messages (>= 1).
    backpressure : bool
        True: RELIABLE, KEEP_ALL (bounded by :data:`KEEP_ALL_LIMIT`): a reader that lags
        makes a waiting writer wait. False: :func:`drive_qos` ``(depth)``.

    Returns
    -------
    rclpy.qos.QoSProfile

    """
    if not backpressure:
        return drive_qos(depth)
    return QoSProfile(depth=KEEP_ALL_LIMIT, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_ALL)


def latched_qos() -> QoSProfile:
    """Return the QoS of results and the scenario: RELIABLE, TRANSIENT_LOCAL, depth 1."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
