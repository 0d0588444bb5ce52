"""
``play``: publish a recorded drive on its topics with its original timing (like ``ros2 bag play``).

Every topic of the bag is played (several ``/vehicle/NAME/imu`` streams too, or the ones
``--topics`` names). Messages are published raw (their stored CDR bytes, no decode) in
bag-time order, paced on the wall clock at ``--rate`` times the recorded speed, with
``/clock`` generated from bag time so nodes with ``use_sim_time`` follow the recording. The
player never bursts: when it falls behind its schedule by more than ``--max-lag`` seconds it
shifts the schedule instead of catching up.

Lossless by acknowledgement, not by a rate limit: the drive topics are RELIABLE, and after
every ``--ack-every`` messages the player waits until each matched subscriber has
acknowledged all it was sent (``Publisher.wait_for_all_acked``). It therefore never runs more
than one batch ahead of its slowest subscriber and never overwrites an unacknowledged
message in its history (depth :data:`QOS_DEPTH`). Its writers send a heartbeat every
:data:`HEARTBEAT_PERIOD_NS` ns (a Fast DDS profile of this process only, unless the caller set
one), so an acknowledgement takes milliseconds instead of Fast DDS's default 3 s heartbeat
period. When waiting for acknowledgements makes it fall behind the schedule it warns once
with the rate its subscribers did take (measured in that batch) and plays slower: a
subscriber that is slower than ``--rate`` asks slows the player down instead of losing
messages. The graph's nodes read with ``backpressure`` (KEEP_ALL readers with a bounded
history, :func:`driveby_ros.qos.input_qos`): such a reader stops acknowledging while its
application lags, so the player waits for the application, not only for its DDS layer. (A
subscriber with a KEEP_LAST history acknowledges a message when it is queued, not when its
callback ran; one that lags by more than its depth still loses the oldest.)

Before the first message the player waits (``--wait-for-subscribers``, default
:data:`DEFAULT_WAIT_S` s) until every played topic has a subscriber, or until some have and no
new one appeared for :data:`SETTLE_S` s (discovery of a node's subscriptions arrives
together), so a graph started beside it gets the drive from its first message. The scenario
topic (``/bridge_sim/scenario``) is published transient-local, so a late subscriber still
gets it. This is the only module of the package besides the node that imports rclpy.
"""
import argparse
import importlib
import os
import sys
import tempfile
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from driveby_common import drive_bag
from driveby_ros.qos import drive_qos, latched_qos

#: Depth of every publisher's history (the subscribers' should be at least this).
QOS_DEPTH = 1000
#: Default number of messages between two waits for acknowledgements (at most QOS_DEPTH / 2).
ACK_EVERY = 100
#: Default time to wait for subscribers before the first message, s.
DEFAULT_WAIT_S = 30.0
#: Time without a new subscriber after which discovery is taken as finished, s.
SETTLE_S = 1.0
#: Heartbeat period of the player's reliable writers, ns (Fast DDS's default is 3 s).
HEARTBEAT_PERIOD_NS = 10_000_000
_PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
_WRITER_PROFILE = f'''<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="driveby_play_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_PERIOD_NS}</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
'''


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
        'topics with its original timing and /clock. Lossless: between batches it waits '
        'until every subscriber acknowledged what it was sent, and plays slower (with one '
        'warning) when the subscribers take less than --rate asks for.')
    parser.add_argument('bag', help='bag directory, .mcap or .db3 file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default 1.0; 10 = ten times faster)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='publish only these topics (default: every topic of the bag)')
    parser.add_argument('--clock-hz', type=float, default=100.0,
                        help='publish /clock at this rate of bag time (default 100; 0 = no '
                        'generated clock, republish a recorded /clock instead)')
    parser.add_argument('--wait-for-subscribers', type=float, default=DEFAULT_WAIT_S,
                        metavar='S',
                        help='before the first message, wait up to S seconds until every '
                        'topic has a subscriber, or some have and no new one appeared for '
                        f'{SETTLE_S:g} s (default {DEFAULT_WAIT_S:g}; after S s without any '
                        'subscriber it warns and plays anyway; 0 = do not wait)')
    parser.add_argument('--ack-every', type=int, default=ACK_EVERY, metavar='N',
                        help='wait for acknowledgements after every N messages (default '
                        f'{ACK_EVERY}, at most {QOS_DEPTH // 2}; 0 = never, may lose messages)')
    parser.add_argument('--ack-timeout', type=float, default=10.0, metavar='S',
                        help='longest wait for one batch\'s acknowledgements (default 10)')
    parser.add_argument('--delay', type=float, default=0.0, metavar='S',
                        help='sleep S seconds after creating the publishers')
    parser.add_argument('--linger', type=float, default=1.0, metavar='S',
                        help='after the last message, wait up to S seconds until reliable '
                        'subscribers acknowledged everything (default 1)')
    parser.add_argument('--max-lag', type=float, default=0.05, metavar='S',
                        help='largest lag behind schedule that is caught up (default 0.05)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return parser


def _validate(args):
    for name in ('rate', 'clock_hz', 'wait_for_subscribers', 'ack_timeout', 'delay', 'linger',
                 'max_lag'):
        value = getattr(args, name)
        if not value >= 0.0 or (name in ('rate', 'ack_timeout') and value == 0.0):
            bound = '> 0' if name in ('rate', 'ack_timeout') else '>= 0'
            msg = f'--{name.replace("_", "-")}={value} must be {bound}'
            raise drive_bag.DriveBagError(msg)
    if not 0 <= args.ack_every <= QOS_DEPTH // 2:
        msg = f'--ack-every={args.ack_every} must be in [0, {QOS_DEPTH // 2}]'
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
        acked = True
        for pub in pubs:
            left = max(deadline - time.monotonic(), 0.0)
            acked = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and acked
        return acked

    def unsubscribed(self):
        """Topics that have no subscriber yet."""
        return [t for t, p in self._pubs.items() if p.get_subscription_count() == 0]

    @property
    def topic_names(self):
        """Return the played topics (without the generated ``/clock``)."""
        return list(self._pubs)


def wait_for_subscribers(node, timeout_s, *, settle_s=SETTLE_S):
    """
    Wait until every topic of ``node`` has a subscriber, or discovery has settled.

    Parameters
    ----------
    node
        Has ``unsubscribed()`` (topics without a subscriber) and ``topic_names``.
    timeout_s : float
        Longest wait, s.
    settle_s : float
        Return early once some topics have subscribers and the set has not changed for
        this long, s.

    Returns
    -------
    list of str
        The topics still without a subscriber.

    """
    deadline = time.monotonic() + timeout_s
    last, changed = None, time.monotonic()
    while True:
        lonely = node.unsubscribed()
        now = time.monotonic()
        if not lonely or now >= deadline:
            return lonely
        if lonely != last:
            last, changed = lonely, now
        elif len(lonely) < len(node.topic_names) and now - changed >= settle_s:
            return lonely
        time.sleep(0.02)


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

    def due(self, t_ns):
        """Return the wall time (``time.monotonic``) at which bag time ``t_ns`` is due."""
        return self.start_wall + (t_ns - self.t0_ns) * 1e-9 / self.rate

    def wait(self, t_ns):
        """Sleep until bag time ``t_ns`` is due."""
        now = time.monotonic()
        if self.t0_ns is None:
            self.t0_ns, self.start_wall = t_ns, now
        due = self.due(t_ns)
        if due > now:
            time.sleep(due - now)
            self.burst = 0
            return
        self.burst += 1
        if now - due > self.max_lag_s or self.burst > self.max_burst:
            self.start_wall += now - due
            self.burst = 0
            self.shifts += 1


class AckPacer:
    """
    Wait for acknowledgements every ``every`` messages; report when that slows the player.

    ``on_slow(taken_msg_s)`` is called once, the first time a batch's acknowledgements
    arrive later than the schedule allows (by more than the schedule's ``max_lag_s``), with
    the rate the subscribers took in that batch (messages / wall time of the batch, msg/s).
    ``on_timeout(timeout_s)`` is called once if a wait times out.
    """

    def __init__(self, node, schedule, *, every=ACK_EVERY, timeout_s=10.0, on_slow=None,
                 on_timeout=None):
        self.node = node
        self.schedule = schedule
        self.every = int(every)
        self.timeout_s = float(timeout_s)
        self.on_slow = on_slow
        self.on_timeout = on_timeout
        self.pending = 0
        self.batch_start = None
        self.slowed = False
        self.timed_out = False

    def sent(self, t_ns):
        """Count one published message of bag time ``t_ns``; wait when a batch is full."""
        if self.batch_start is None:
            self.batch_start = time.monotonic()
        self.pending += 1
        if not self.every or self.pending < self.every:
            return
        acked = self.node.wait_for_acks(self.timeout_s)
        now = time.monotonic()
        if not acked and not self.timed_out:
            self.timed_out = True
            if self.on_timeout is not None:
                self.on_timeout(self.timeout_s)
        late = now - self.schedule.due(t_ns)
        if late > self.schedule.max_lag_s and not self.slowed:
            self.slowed = True
            if self.on_slow is not None:
                self.on_slow(self.pending / max(now - self.batch_start, 1e-9))
        self.pending, self.batch_start = 0, now


def play(node, messages, *, rate=1.0, clock_hz=100.0, max_lag_s=0.05,
         max_burst=QOS_DEPTH // 4, ack_every=ACK_EVERY, ack_timeout_s=10.0, on_slow=None,
         on_timeout=None, progress=None):
    """
    Publish ``messages`` ((topic, log_t_ns, data) in time order) paced on the wall clock.

    ``/clock`` is published every ``1 / clock_hz`` s of bag time (none when 0). Every
    ``ack_every`` messages (clock included; 0 = never) it waits up to ``ack_timeout_s`` for
    ``node.wait_for_acks``; ``on_slow`` and ``on_timeout`` are those of :class:`AckPacer`.
    Returns the :class:`Schedule` after the last message (``count`` published, ``shifts``
    slow-downs, ``slowed`` True if acknowledgements held the player back).
    """
    clock_step_ns = int(round(1e9 / clock_hz)) if clock_hz > 0 else 0
    schedule = Schedule(rate, max_lag_s=max_lag_s, max_burst=max_burst)
    pacer = AckPacer(node, schedule, every=ack_every, timeout_s=ack_timeout_s,
                     on_slow=on_slow, on_timeout=on_timeout)
    next_clock = None
    count = 0
    for topic, t_ns, data in messages:
        if next_clock is None:
            next_clock = t_ns
        if clock_step_ns:
            while next_clock <= t_ns:
                schedule.wait(next_clock)
                node.publish_clock(next_clock)
                pacer.sent(next_clock)
                next_clock += clock_step_ns
        schedule.wait(t_ns)
        node.publish_raw(topic, data)
        pacer.sent(t_ns)
        count += 1
        if progress is not None:
            progress(count, t_ns - schedule.t0_ns)
    schedule.count = count
    schedule.slowed = pacer.slowed
    return schedule


def _select_topics(args, info):
    """Return the bag topics to publish (``--topics``; without a recorded /clock if generated)."""
    topics = info.topics
    if args.topics:
        missing = sorted(set(args.topics) - {t.name for t in topics})
        if missing:
            names = ', '.join(t.name for t in topics)
            msg = f'{args.bag}: no topic {", ".join(missing)} (topics: {names})'
            raise drive_bag.MissingTopicError(msg)
    selected = [t for t in topics if not args.topics or t.name in args.topics]
    if args.clock_hz > 0:
        selected = [t for t in selected if t.name != drive_bag.CLOCK_TOPIC]
    for topic in selected:
        _message_class(topic.msgtype)
    return selected


def _writer_profile():
    """
    Point Fast DDS at the player's writer profile (short heartbeat), unless the caller has one.

    Returns the temporary file to remove once the node exists, or None.
    """
    if any(os.environ.get(name) for name in _PROFILE_VARS):
        return None
    handle, path = tempfile.mkstemp(prefix='driveby_play_', suffix='.xml')
    with os.fdopen(handle, 'w') as f:
        f.write(_WRITER_PROFILE)
    os.environ[_PROFILE_VARS[0]] = path
    return path


def _say(args, text):
    if not args.quiet:
        print(f'play: {text}', file=sys.stderr, flush=True)


def _run(args, node, selected, info):
    """Wait for subscribers, play the bag, wait for the last acknowledgements."""
    lonely = wait_for_subscribers(node, args.wait_for_subscribers)
    if args.wait_for_subscribers and lonely:
        if len(lonely) == len(node.topic_names):
            _say(args, f'warning: no subscriber on any topic after '
                 f'{args.wait_for_subscribers:g} s; playing anyway')
        else:
            _say(args, f'no subscriber on {", ".join(lonely)}; playing')
    if args.delay:
        time.sleep(args.delay)
    names = {t.name for t in selected}
    stream = ((topic, t_ns, data) for topic, _, t_ns, data
              in drive_bag.iter_messages(args.bag, topics=names))
    total = sum(t.message_count for t in selected)
    asked = _message_rate(selected, info.duration_ns) * args.rate
    last = [time.monotonic()]
    played_ns = [0]

    def progress(count, elapsed_ns):
        played_ns[0] = elapsed_ns
        now = time.monotonic()
        if now - last[0] > 2.0:
            last[0] = now
            _say(args, f'{count}/{total} messages, bag time {elapsed_ns * 1e-9:.2f} s')

    def on_slow(taken):
        _say(args, f'warning: the subscribers took {taken:.0f} msg/s, less than the about '
             f'{asked:.0f} msg/s that --rate {args.rate:g} asks for; playing slower, '
             'without loss')

    def on_timeout(timeout_s):
        _say(args, f'warning: a subscriber did not acknowledge within {timeout_s:g} s '
             '(--ack-timeout); going on, it may lose messages')

    started = time.monotonic()
    done = play(node, stream, rate=args.rate, clock_hz=args.clock_hz, max_lag_s=args.max_lag,
                ack_every=args.ack_every, ack_timeout_s=args.ack_timeout, on_slow=on_slow,
                on_timeout=on_timeout, progress=progress)
    slow = f', slowed down {done.shifts} time(s)' if done.shifts else ''
    achieved = played_ns[0] * 1e-9 / max(time.monotonic() - started, 1e-9)
    _say(args, f'published {done.count} messages{slow}; achieved rate {achieved:.2f} '
         f'(asked {args.rate:g})')
    node.wait_for_acks(args.linger)


def main(argv=None):
    """Entry point of ``play``; ROS arguments (``--ros-args ...``) go to rclpy."""
    from rclpy.utilities import remove_ros_args
    full = list(sys.argv) if argv is None else ['play', *argv]
    args = build_parser().parse_args(remove_ros_args(full)[1:])
    try:
        _validate(args)
        info = drive_bag.bag_info(args.bag)
        selected = _select_topics(args, info)
    except drive_bag.DriveBagError as exc:
        print(f'play: error: {exc}', file=sys.stderr)
        return 2
    profile = _writer_profile()
    node = None
    try:
        rclpy.init(args=full)
        node = BagPlayer(selected, drive_qos(QOS_DEPTH), latched=latched_qos(),
                         clock=args.clock_hz > 0)
        _run(args, node, selected, info)
    except drive_bag.DriveBagError as exc:
        print(f'play: error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if profile is not None:
            os.unlink(profile)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
