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


def run_node(name, node_cls, qos_of, *, errors=(), executor_factory=make_executor,
             on_done=None, on_close=None, args=None):
    """
    Run one node until it is done, Ctrl-C or an external shutdown; return the exit code.

    ``node_cls()`` builds the node (declares and validates its parameters); the node joins
    the executor, then ``node.start(qos_of(node))`` creates its topics and logs that it is
    up. The loop ends when rclpy shuts down or the node's ``done`` attribute turns true
    (``on_done(node)`` runs then). ``errors`` is a sequence of ``(exception class, exit
    code, log prefix)``: the first class that matches logs ``prefix + message`` as FATAL and
    gives the exit code; Ctrl-C and an external shutdown give 0. ``on_close(node)`` runs
    before the node is destroyed. ``spin_once``, not ``spin``: the EventsExecutor's
    ``spin()`` does not pass a callback's exception on.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    caught = tuple(c for cls, _, _ in errors for c in (cls if isinstance(cls, tuple) else (cls,)))
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_cls()
        executor = executor_factory()
        executor.add_node(node)
        node.start(qos_of(node))
        while rclpy.ok() and not getattr(node, 'done', False):
            executor.spin_once(timeout_sec=0.1)
        if getattr(node, 'done', False) and on_done is not None:
            on_done(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except caught as exc:
        cls, code, prefix = next(e for e in errors if isinstance(exc, e[0]))
        logger = node.get_logger() if node is not None else rclpy.logging.get_logger(name)
        logger.fatal(f'{prefix}{exc}')
    finally:
        if node is not None:
            if on_close is not None:
                on_close(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
