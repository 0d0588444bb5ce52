"""
``play``: publish a recorded drive on its topics with its original timing (like ``ros2 bag play``).

Messages are published raw (their stored CDR bytes, no decode) in bag-time order, paced on
the wall clock at ``--rate`` times the recorded speed, with ``/clock`` generated from bag
time so nodes with ``use_sim_time`` follow the recording. The player never bursts: when it
falls behind its schedule by more than ``--max-lag`` seconds it shifts the schedule instead
of catching up, so the instantaneous rate never exceeds the recorded rate times ``--rate``
and a subscriber with a KEEP_LAST depth of 1000 that keeps up on average loses nothing.

The scenario topic (``/bridge_sim/scenario``) is published transient-local, so a late
subscriber still gets it. This is the only module of the package besides the node that
imports rclpy.
"""
import argparse
import importlib
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from driveby_common import drive_bag
from driveby_ros.qos import drive_qos, latched_qos

#: Depth of every publisher's history (the subscribers' should be at least this).
QOS_DEPTH = 1000
#: Total message rate that Python subscribers here take without loss (bridge_sim_node's).
LOSSLESS_MSG_S = 3000.0


def _message_rate(topics, duration_ns):
    """Return the recorded messages per second of bag time."""
    total = sum(t.message_count for t in topics)
    return total / max(duration_ns * 1e-9, 1e-3)


def _message_class(msgtype):
    """Import the rclpy message class of ``'pkg/msg/Type'``."""
    try:
        pkg, kind, name = msgtype.split('/')
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        msg = f'message type {msgtype} is not installed (no Python module {msgtype})'
        raise drive_bag.MessageTypeError(msg) from None


def build_parser():
    """Return the argument parser of ``play``."""
    parser = argparse.ArgumentParser(
        prog='play', description='Publish a recorded drive (rosbag2, MCAP or sqlite3) on its '
        'topics with its original timing and /clock.')
    parser.add_argument('bag', help='bag directory, .mcap or .db3 file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default 1.0; 10 = ten times faster)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='publish only these topics (default: all)')
    parser.add_argument('--clock-hz', type=float, default=100.0,
                        help='publish /clock at this rate of bag time (default 100; 0 = no '
                        'generated clock, republish a recorded /clock instead)')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds until every topic has a subscriber')
    parser.add_argument('--delay', type=float, default=0.0, metavar='S',
                        help='sleep S seconds after creating the publishers')
    parser.add_argument('--linger', type=float, default=1.0, metavar='S',
                        help='keep publishers alive S seconds after the last message so '
                        'reliable subscribers acknowledge everything (default 1)')
    parser.add_argument('--max-lag', type=float, default=0.05, metavar='S',
                        help='largest lag behind schedule that is caught up (default 0.05)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return parser


def _validate(args):
    for name in ('rate', 'clock_hz', 'wait_for_subscribers', 'delay', 'linger', 'max_lag'):
        value = getattr(args, name)
        if not value >= 0.0 or (name == 'rate' and value == 0.0):
            bound = '> 0' if name == 'rate' else '>= 0'
            msg = f'--{name.replace("_", "-")}={value} must be {bound}'
            raise drive_bag.DriveBagError(msg)


class BagPlayer(Node):
    """Node that owns one publisher per played topic (QoS chosen by the caller)."""

    def __init__(self, topics, qos, *, latched=None, clock=True):
        super().__init__('drive_player')
        self._pubs = {}
        for topic in topics:
            use = latched if topic.name == drive_bag.SCENARIO_TOPIC and latched else qos
            self._pubs[topic.name] = self.create_publisher(
                _message_class(topic.msgtype), topic.name, use)
        self._clock = None
        if clock:
            from rosgraph_msgs.msg import Clock
            self._clock = self.create_publisher(Clock, drive_bag.CLOCK_TOPIC, qos)

    def publish_raw(self, topic, data):
        """Publish stored CDR bytes on ``topic``."""
        self._pubs[topic].publish(bytes(data))

    def publish_clock(self, t_ns):
        """Publish ``/clock`` at bag time ``t_ns``."""
        if self._clock is not None:
            self._clock.publish(drive_bag.encode_clock([t_ns])[0])

    def wait_for_acks(self, timeout_s):
        """Wait up to ``timeout_s`` until reliable subscribers acknowledged everything."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout_s
        pubs = list(self._pubs.values()) + ([self._clock] if self._clock else [])
        for pub in pubs:
            left = max(deadline - time.monotonic(), 0.0)
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def unsubscribed(self):
        """Topics that have no subscriber yet."""
        return [t for t, p in self._pubs.items() if p.get_subscription_count() == 0]


class Schedule:
    """
    Wall-clock schedule of bag time ``t_ns``: due at ``start + (t_ns - t0) / rate``.

    A message that is late by at most ``max_lag_s`` is sent at once (catching up), but never
    more than ``max_burst`` in a row; a longer lag or burst shifts the schedule instead, so
    the player slows down rather than flood its subscribers.
    """

    def __init__(self, rate, *, max_lag_s=0.05, max_burst=QOS_DEPTH // 4):
        self.rate = float(rate)
        self.max_lag_s = float(max_lag_s)
        self.max_burst = int(max_burst)
        self.start_wall = None
        self.t0_ns = None
        self.burst = 0
        self.shifts = 0

    def wait(self, t_ns):
        """Sleep until bag time ``t_ns`` is due."""
        now = time.monotonic()
        if self.t0_ns is None:
            self.t0_ns, self.start_wall = t_ns, now
        due = self.start_wall + (t_ns - self.t0_ns) * 1e-9 / self.rate
        if due > now:
            time.sleep(due - now)
            self.burst = 0
            return
        self.burst += 1
        if now - due > self.max_lag_s or self.burst > self.max_burst:
            self.start_wall += now - due
            self.burst = 0
            self.shifts += 1


def play(node, messages, *, rate=1.0, clock_hz=100.0, max_lag_s=0.05,
         max_burst=QOS_DEPTH // 4, progress=None):
    """
    Publish ``messages`` ((topic, log_t_ns, data) in time order) paced on the wall clock.

    ``/clock`` is published every ``1 / clock_hz`` s of bag time (none when 0). Returns the
    :class:`Schedule` after the last message (``count`` published, ``shifts`` slow-downs).
    """
    clock_step_ns = int(round(1e9 / clock_hz)) if clock_hz > 0 else 0
    schedule = Schedule(rate, max_lag_s=max_lag_s, max_burst=max_burst)
    next_clock = None
    count = 0
    for topic, t_ns, data in messages:
        if next_clock is None:
            next_clock = t_ns
        if clock_step_ns:
            while next_clock <= t_ns:
                schedule.wait(next_clock)
                node.publish_clock(next_clock)
                next_clock += clock_step_ns
        schedule.wait(t_ns)
        node.publish_raw(topic, data)
        count += 1
        if progress is not None:
            progress(count, t_ns - schedule.t0_ns)
    schedule.count = count
    return schedule


def main(argv=None):
    """Entry point of ``play``; ROS arguments (``--ros-args ...``) go to rclpy."""
    from rclpy.utilities import remove_ros_args
    full = list(sys.argv) if argv is None else ['play', *argv]
    args = build_parser().parse_args(remove_ros_args(full)[1:])
    try:
        _validate(args)
        info = drive_bag.bag_info(args.bag)
        topics = info.topics
        if args.topics:
            missing = sorted(set(args.topics) - {t.name for t in topics})
            if missing:
                names = ', '.join(t.name for t in topics)
                msg = f'{args.bag}: no topic {", ".join(missing)} (topics: {names})'
                raise drive_bag.MissingTopicError(msg)
        selected = [t for t in topics if not args.topics or t.name in args.topics]
        generate_clock = args.clock_hz > 0
        if generate_clock:
            selected = [t for t in selected if t.name != drive_bag.CLOCK_TOPIC]
        for topic in selected:
            _message_class(topic.msgtype)
    except drive_bag.DriveBagError as exc:
        print(f'play: error: {exc}', file=sys.stderr)
        return 2
    rclpy.init(args=full)
    node = None
    try:
        node = BagPlayer(selected, drive_qos(QOS_DEPTH), latched=latched_qos(),
                         clock=generate_clock)
        deadline = time.monotonic() + args.wait_for_subscribers
        while node.unsubscribed() and time.monotonic() < deadline:
            time.sleep(0.05)
        lonely = node.unsubscribed()
        if args.wait_for_subscribers and lonely and not args.quiet:
            print(f'play: warning: no subscriber on {", ".join(lonely)} after '
                  f'{args.wait_for_subscribers:g} s; playing anyway', file=sys.stderr)
        if args.delay:
            time.sleep(args.delay)
        names = {t.name for t in selected}
        stream = ((topic, t_ns, data) for topic, _, t_ns, data
                  in drive_bag.iter_messages(args.bag, topics=names))
        total = sum(t.message_count for t in selected)
        last = [time.monotonic()]

        def progress(count, elapsed_ns):
            now = time.monotonic()
            if not args.quiet and now - last[0] > 2.0:
                last[0] = now
                print(f'play: {count}/{total} messages, bag time {elapsed_ns * 1e-9:.2f} s',
                      file=sys.stderr, flush=True)

        rate_msg_s = _message_rate(selected, info.duration_ns) * args.rate
        if rate_msg_s > LOSSLESS_MSG_S and not args.quiet:
            print(f'play: warning: --rate {args.rate:g} gives about {rate_msg_s:.0f} msg/s, '
                  f'more than the {LOSSLESS_MSG_S:.0f} msg/s Python subscribers take here '
                  'without loss', file=sys.stderr)
        done = play(node, stream, rate=args.rate, clock_hz=args.clock_hz,
                    max_lag_s=args.max_lag, progress=progress)
        if not args.quiet:
            slow = f', slowed down {done.shifts} time(s)' if done.shifts else ''
            print(f'play: published {done.count} messages{slow}', file=sys.stderr)
        node.wait_for_acks(args.linger)
    except drive_bag.DriveBagError as exc:
        print(f'play: error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
