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
    Run one node until it is done, a signal or an external shutdown; return the exit code.

    ``node_cls()`` builds the node (declares and validates its parameters); the node joins
    the executor, then ``node.start(qos_of(node))`` creates its topics and logs that it is
    up. The loop ends when rclpy shuts down, SIGINT or SIGTERM arrives, or the node's
    ``done`` attribute turns true (``on_done(node)`` runs then). ``errors`` is a sequence of
    ``(exception class, exit code, log prefix)``: the first class that matches logs
    ``prefix + message`` as FATAL and gives the exit code; a signal and an external shutdown
    give 0. ``on_close(node)`` runs before the node is destroyed. ``spin_once``, not
    ``spin``: the EventsExecutor's ``spin()`` does not pass a callback's exception on.

    Signals are ours, not rclpy's: rclpy's handler shuts the context down and raises
    ``KeyboardInterrupt`` wherever the main thread happens to be, even inside
    ``destroy_node``; the EventsExecutor then dies still holding the node's callbacks and
    its C++ destructor aborts the process (SIGABRT, measured here on 11 of 40 Ctrl-C's).
    Our handlers only set a flag; the loop then takes the node out of the executor, shuts
    the executor down and the context last, in that order.
    """
    import signal
    import sys

    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    caught = tuple(c for cls, _, _ in errors for c in (cls if isinstance(cls, tuple) else (cls,)))
    stop = []

    def on_signal(signum, _frame):
        stop.append(signum)

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:     # e.g. a malformed --ros-args rule: one line, exit code 2
        reason = str(exc).split(', at ')[0]
        print(f'{name}: cannot start: {reason}', file=sys.stderr)
        return 2
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    code = 0
    try:
        node = node_cls()
        executor = executor_factory()
        executor.add_node(node)
        node.start(qos_of(node))
        while rclpy.ok() and not stop and not getattr(node, 'done', False):
            executor.spin_once(timeout_sec=0.1)
        if getattr(node, 'done', False) and on_done is not None:
            on_done(node)
    except ExternalShutdownException:
        pass
    except caught as exc:
        cls, code, prefix = next(e for e in errors if isinstance(exc, e[0]))
        logger = node.get_logger() if node is not None else rclpy.logging.get_logger(name)
        logger.fatal(f'{prefix}{exc}')
    finally:
        if node is not None:
            if executor is not None:
                executor.remove_node(node)
            if on_close is not None:
                on_close(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code
