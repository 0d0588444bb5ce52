"""
The executor of the graph's nodes that take thousands of messages per second.

Shared by ``vehicle_sensor_node`` and ``modeshape_estimator_node`` (and the graph tests'
probe); it imports rclpy, so only node modules and tests import it.
"""
from rclpy.executors import SingleThreadedExecutor


def make_executor(context=None):
    """
    Return the executor for a node that takes thousands of messages per second.

    rclpy's ``EventsExecutor`` (experimental in Jazzy) dispatches callbacks from C++ and
    takes several times the message rate of ``SingleThreadedExecutor`` (measured here: all
    of 5,700 Imu msg/s against about 2,500); the single-threaded one is the fallback.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)
