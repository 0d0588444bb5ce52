"""
bridge_sim_node: the simulated bridge crossing, published paced over ROS 2.

Each pass of a scenario is computed up front with :func:`bridge_sim.simulation.simulate`
and then published at ``real_time_factor`` times real time:

- ``/bridge_sim/imu`` (``sensor_msgs/Imu``, frame ``imu_frame_id``): ideal specific force
  at the sensor (vertical acceleration of the sprung mass plus gravity), one message per
  simulation step; a vehicle with several named accelerometers publishes
  ``/bridge_sim/NAME/imu`` (frame ``NAME``) for each instead;
- ``/bridge_sim/odom`` (``nav_msgs/Odometry``, frame ``bridge``): true chainage of the
  first axle and speed, at ``odom_rate_hz`` (every k-th step);
- ``/clock`` (``rosgraph_msgs/Clock``): the simulation time, at ``clock_rate_hz``.

Stamps are simulation time (``start_time_s`` + time within the drive; passes follow each
other without overlap). This node is the clock source, so it never uses sim time itself.

Pacing (:class:`bridge_sim.pass_stream.Pacer`): a publishing thread sleeps until the next
sample is due (at most every ``publish_period_s``, 1 ms) and publishes the samples whose
time has come, so at 1 kHz and real time each sample leaves at its own millisecond (a
best-effort reader of depth 5, as ``ros2 topic hz``, keeps up); an executor timer at 1 kHz
cost more and woke late on a busy machine. The executor keeps the parameter services.

Flow control (:class:`driveby_ros.pacing.AckGate`): the publishers are RELIABLE, KEEP_LAST
``qos_depth``, and the node never has more than ``max_unacked`` Imu samples out that a
reliable subscriber has not acknowledged: a subscriber that stops acknowledging holds the
stream back instead of being overrun by the writer's history. The drive graph's readers are
KEEP_ALL (:func:`driveby_ros.qos.input_qos`, ``backpressure``): such a reader stops
acknowledging once its application lags by its bounded history, and the sensor node stops
taking input while its own readers hold its output back, so a slow estimator slows this
node down too, and nothing is lost anywhere along the chain. (A KEEP_LAST reader
acknowledges what its DDS layer queued, not what its callbacks took: one that lags by more
than its depth loses the excess, reported downstream as gaps.) The achieved real-time factor
is in the progress lines and the last line; a stall of more than :data:`MAX_BATCH` due
samples also slows the stream down rather than bursting. Factors are accepted up to
:data:`MAX_RTF`.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import sys
import threading
import time

from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from bridge_sim.errors import ConfigError
from bridge_sim.pass_stream import (  # noqa: F401 (public names of this module before)
    messages_per_sim_second, Pacer, pass_stream, PassStream)
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_common.config import check_fields, param
from driveby_common.errors import DrivebyError
from driveby_ros.convert import clock_msg, imu_msg, odom_msg
from driveby_ros.pacing import AckGate, TickThread
from driveby_ros.params import declare_config, watch_config
from driveby_ros.qos import drive_qos
from driveby_ros.runtime import run_node
from driveby_common.bag.topics import accelerometer_topic

NODE_NAME = 'bridge_sim_node'
MAX_RTF = 50.0
"""Largest accepted ``real_time_factor``."""
MAX_BATCH = 500
"""Most samples published in one tick (a catch-up after a stall)."""
ACK_WAIT_S = 0.005
"""Longest wait for acknowledgements within one tick when the window is full, s."""


@dataclass(frozen=True)
class BridgeSimNodeConfig:
    """Parameters of ``bridge_sim_node`` (YAML: ``config/bridge_sim.yaml``)."""

    scenario: str = param('paper_2ms', 'Scenario name (see bridge_sim.scenario.list_scenarios) or '
                          'path of a scenario YAML file', read_only=True)
    speed_m_s: float = param(0.0, 'Test vehicle speed override in m/s; 0 = the scenario\'s',
                             lo=0.0, hi=100.0, read_only=True)
    roughness: str = param('', 'Road roughness override: none or ISO 8608 class A-H; empty = '
                           'the scenario\'s', choices=('', 'none', 'A', 'B', 'C', 'D', 'E',
                                                       'F', 'G', 'H'), read_only=True)
    traffic: str = param('', 'Accompanying traffic override: none, paper (Table 2); empty = '
                         'the scenario\'s', choices=('', 'none', 'paper'), read_only=True)
    seed: int = param(-1, 'Seed of the roughness and traffic draws; -1 = the scenario\'s',
                      lo=-1, hi=2 ** 31 - 1, read_only=True)
    passes: int = param(1, 'Number of crossings to publish, each with approach and exit',
                        lo=1, hi=100_000, read_only=True)
    redraw_per_pass: bool = param(False, 'New roughness / traffic draws for every pass; '
                                  'otherwise every pass repeats the first',
                                  read_only=True)
    real_time_factor: float = param(1.0, 'Simulated seconds per wall-clock second (4.0 = four '
                                    'times faster than real time)', lo=0.01, hi=MAX_RTF)
    odom_rate_hz: float = param(100.0, 'Rate of /bridge_sim/odom in Hz (rounded to a whole '
                                'number of simulation steps)', lo=0.1, hi=1.0e6,
                                read_only=True)
    clock_rate_hz: float = param(100.0, 'Rate of /clock in simulated Hz', lo=1.0, hi=1.0e6,
                                 read_only=True)
    start_time_s: float = param(1.0, 'Simulation time of the first sample in s (sim time 0 '
                                'means "no clock yet" to ROS tools)', lo=0.0, hi=1.0e9,
                                read_only=True)
    publish_period_s: float = param(0.001, 'Wall-clock period of the publishing tick in s '
                                    '(each tick publishes the samples whose time has come)',
                                    lo=0.001, hi=1.0, read_only=True)
    qos_depth: int = param(10000, 'History depth of the RELIABLE, KEEP_LAST publishers; at '
                           'least twice max_unacked', lo=8, hi=1_000_000, read_only=True)
    max_unacked: int = param(5000, 'Most Imu samples out that a reliable subscriber has not '
                             'acknowledged: the node waits (slows down) rather than publish '
                             'more (Fast DDS acknowledges in groups of about 1000 Imu '
                             'messages: keep it well above); 0 = no flow control',
                             lo=0, hi=500_000, read_only=True)
    wait_for_subscribers: int = param(1, 'Before publishing, wait until every Imu topic and '
                                      '/bridge_sim/odom have this many subscribers (1: the '
                                      'sensor node of the drive graph; 0 = start at once)',
                                      lo=0, hi=1000, read_only=True)
    wait_timeout_s: float = param(30.0, 'Longest wait for subscribers in s; then the node '
                                  'starts anyway with a warning', lo=0.0, hi=3600.0,
                                  read_only=True)
    settle_s: float = param(0.5, 'Pause after the subscribers matched, so that they match '
                            'this node too, in s', lo=0.0, hi=60.0, read_only=True)
    progress_period_s: float = param(2.0, 'Wall-clock period of the progress log line in s',
                                     lo=0.1, hi=3600.0)
    imu_frame_id: str = param('vehicle_imu', 'frame_id of /bridge_sim/imu', read_only=True)
    odom_frame_id: str = param('bridge', 'frame_id of /bridge_sim/odom', read_only=True)
    child_frame_id: str = param('vehicle', 'child_frame_id of /bridge_sim/odom',
                                read_only=True)

    def __post_init__(self):
        check_fields(self, ConfigError)
        if 2 * self.max_unacked > self.qos_depth:
            msg = (f'max_unacked={self.max_unacked} must be at most half of '
                   f'qos_depth={self.qos_depth} (the history holds what is not acknowledged)')
            raise ConfigError(msg)


def scenario_overrides(config: BridgeSimNodeConfig) -> dict:
    """Return the keyword overrides of :func:`bridge_sim.scenario.load_scenario`."""
    overrides = {}
    if config.speed_m_s > 0.0:
        overrides['speed_m_s'] = config.speed_m_s
    if config.roughness:
        overrides['roughness'] = config.roughness
    if config.traffic:
        overrides['traffic'] = config.traffic == 'paper'
    if config.seed >= 0:
        overrides['seed'] = config.seed
    if config.redraw_per_pass:
        overrides['redraw_per_pass'] = True
    return overrides


def load_node_scenario(config: BridgeSimNodeConfig):
    """Return the scenario the node runs (name or file plus the parameter overrides)."""
    return load_scenario(config.scenario, **scenario_overrides(config))


class BridgeSimNode(Node):
    """
    Publish the passes of a scenario paced on the wall clock and on acknowledgements.

    Construct (parameters are declared and checked, the scenario is loaded), then call
    :meth:`start` with the QoS profile chosen by the caller and spin; ``done`` turns True
    once the last pass was published and acknowledged. Keyword arguments go to
    ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.config = declare_config(self, BridgeSimNodeConfig, error_cls=ConfigError)
        if self.get_parameter('use_sim_time').value:
            msg = ('use_sim_time=true is not allowed for bridge_sim_node: it is the /clock '
                   'source and stamps with simulation time itself')
            raise ConfigError(msg)
        self.done = False
        self.scenario = load_node_scenario(self.config)
        self._result = None
        self._warned_behind = False
        self._stream = None
        self._pacer = None
        self._gate = None
        self._pass_index = 0
        self._t0_ns = int(round(self.config.start_time_s * 1e9))
        self._state = 'idle'
        self._wait_started = None
        self._settle_until = None
        self._last_progress = None
        self._published = 0
        self._sim_done_s = 0.0      # sim time of the passes published completely
        self._publish_started = None
        self.achieved_rtf = 0.0
        """Real-time factor achieved so far (simulated s per wall s of publishing)."""
        self._lock = threading.Lock()       # the publishing thread's state
        self._thread = None
        watch_config(self, BridgeSimNodeConfig, self._on_config, error_cls=ConfigError)

    # --- set-up ---

    def start(self, qos: QoSProfile) -> None:
        """Compute the first pass, create the publishers and start the publishing timer."""
        cfg = self.config
        self._max_batch = max(1, min(qos.depth // 4, MAX_BATCH))
        self._prepare_pass(0)
        s = self._stream
        self._imu_pubs = [self.create_publisher(Imu, accelerometer_topic(name, truth=True), qos)
                          for name in s.sensor_names]
        self._imu_frames = [name or cfg.imu_frame_id for name in s.sensor_names]
        self._odom_pub = self.create_publisher(Odometry, '/bridge_sim/odom', qos)
        self._clock_pub = self.create_publisher(Clock, '/clock', qos)
        # the Imu writers carry the stream; the sparse odometry and clock are acknowledged
        # only on the periodic heartbeat, which would throttle the stream for nothing
        self._gate = AckGate(self._imu_pubs, max(cfg.max_unacked, 1))
        rate = messages_per_sim_second(s) * cfg.real_time_factor
        self.get_logger().info(
            f'scenario {cfg.scenario!r}: {cfg.passes} pass(es) of '
            f'{(s.end_ns - int(s.t_ns[0])) * 1e-9:.2f} s sim time, bridge {s.length_m:g} m, '
            f'{len(s.sensor_names)} accelerometer(s), real_time_factor '
            f'{cfg.real_time_factor:g} ({rate:.0f} msg/s), at most {cfg.max_unacked} '
            'samples unacknowledged')
        self._wait_started = time.monotonic()
        self._state = 'waiting' if cfg.wait_for_subscribers > 0 else 'publishing'
        # publishing runs in its own thread that sleeps until the next sample is due: an
        # executor timer at 1 kHz costs a fifth of a core and wakes late on a busy machine
        # (measured: 440 ticks/s, bursts of 6 and more); the executor keeps the parameter
        # services and passes the thread's failure on
        self._thread = TickThread(self._tick_locked, period_s=cfg.publish_period_s,
                                  idle_s=max(cfg.publish_period_s, 0.01),
                                  name='bridge_sim_publisher')
        self._watch = self.create_timer(0.05, self._thread.check,
                                        clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._thread.start()

    def _tick_locked(self):
        """Publish what is due; return when to run again (None: idle, inf: finished)."""
        with self._lock:
            self._tick()
            if self.done:
                return math.inf
            return self._pacer.next_due_s() if self._state == 'publishing' else None

    def destroy_node(self) -> None:
        """Stop the publishing thread, then destroy the node."""
        if self._thread is not None:
            self._thread.stop()
        super().destroy_node()

    def _prepare_pass(self, index: int) -> None:
        if index == 0 or self.config.redraw_per_pass or self._result is None:
            t_start = time.monotonic()
            self._result = simulate(self.scenario, pass_index=index)
            self.get_logger().info(
                f'pass {index + 1}/{self.config.passes}: simulated in '
                f'{time.monotonic() - t_start:.1f} s')
        length_m = float(self.scenario.bridge.length_m)
        self._stream = pass_stream(self._result, t0_ns=self._t0_ns,
                                   odom_rate_hz=self.config.odom_rate_hz,
                                   clock_rate_hz=self.config.clock_rate_hz,
                                   length_m=length_m)
        self._t0_ns = self._stream.end_ns + self._stream.dt_ns
        self._pass_index = index
        self._pacer = Pacer(self._stream.t_ns, self.config.real_time_factor, self._max_batch)
        self._pass_offset = 0 if self._gate is None else self._gate.sent

    def _on_config(self, config: BridgeSimNodeConfig) -> None:
        with self._lock:
            old, self.config = self.config, config
            if self._pacer is not None and config.real_time_factor != old.real_time_factor:
                self._pacer.set_rtf(config.real_time_factor, time.monotonic())
        if config.real_time_factor != old.real_time_factor:
            self.get_logger().info(f'real_time_factor set to {config.real_time_factor:g}')

    # --- publishing ---

    def _tick(self) -> None:
        now = time.monotonic()
        if self._state == 'waiting':
            self._wait(now)
            return
        if self._state != 'publishing':
            return
        cfg = self.config
        limit = None
        if cfg.max_unacked > 0:
            self._gate.keep_window(ACK_WAIT_S)
            limit = self._gate.limit() - self._pass_offset
        if self._publish_started is None:
            self._publish_started = now
        batch = self._pacer.due(now, limit)
        self._publish(batch)
        self._gate.published(batch.stop - batch.start)
        self.achieved_rtf = (self._sim_done_s + self._pacer.sim_released_s()) / max(
            now - self._publish_started, 1e-9)
        if self._pacer.behind:
            self._pacer.behind = False
            if not self._warned_behind:
                self._warned_behind = True
                self.get_logger().warning(
                    f'cannot keep real_time_factor {cfg.real_time_factor:g}: more than '
                    f'{self._max_batch} samples due in one tick; slowing down')
        if self._last_progress is None or now - self._last_progress >= cfg.progress_period_s:
            self._last_progress = now
            self._log_progress()
        if self._pacer.done:
            self._end_pass()

    def _wait(self, now: float) -> None:
        cfg = self.config
        # the writers' own count: a subscriber is matched once this node's writer has
        # matched its reader (what it sees of the graph can be ahead of that)
        count = min(p.get_subscription_count() for p in self._imu_pubs + [self._odom_pub])
        topics = 'the Imu topic(s) and /bridge_sim/odom'
        if self._settle_until is None:
            if count >= cfg.wait_for_subscribers:
                self.get_logger().info(f'{count} subscriber(s) on {topics}; starting')
                self._settle_until = now + cfg.settle_s
            elif now - self._wait_started > cfg.wait_timeout_s:
                self.get_logger().warning(
                    f'only {count} of {cfg.wait_for_subscribers} subscriber(s) on {topics} '
                    f'after {cfg.wait_timeout_s:g} s; starting anyway')
                self._settle_until = now
        if self._settle_until is not None and now >= self._settle_until:
            self._state = 'publishing'
            self._pacer = Pacer(self._stream.t_ns, cfg.real_time_factor, self._max_batch)

    def _publish(self, batch: slice) -> None:
        s = self._stream
        cfg = self.config
        imu = list(zip(self._imu_pubs, self._imu_frames, s.forces_m_s2))
        for i in range(batch.start, batch.stop):
            t_ns = int(s.t_ns[i])
            if i % s.clock_every == 0:
                self._clock_pub.publish(clock_msg(t_ns))
            for pub, frame, force in imu:
                pub.publish(imu_msg(t_ns, float(force[i]), frame))
            if i % s.odom_every == 0:
                self._odom_pub.publish(odom_msg(t_ns, float(s.chainage_m[i]),
                                                float(s.speed_m_s[i]), cfg.odom_frame_id,
                                                cfg.child_frame_id))
        self._published += batch.stop - batch.start

    def _log_progress(self) -> None:
        s = self._stream
        i = max(self._pacer.next_index - 1, 0)
        x = float(s.chainage_m[i])
        pct = 100.0 * min(max(x / s.length_m, 0.0), 1.0)
        where = ('approach' if x < 0.0 else 'exit' if x > s.length_m else 'on bridge')
        self.get_logger().info(
            f'pass {self._pass_index + 1}/{self.config.passes}: chainage {x:7.2f} m of '
            f'{s.length_m:g} m ({pct:3.0f} %, {where}), sim time '
            f'{s.t_ns[i] * 1e-9:.2f} s, real-time factor {self.achieved_rtf:.2f} '
            f'(asked {self.config.real_time_factor:g}; {self._gate.waits} waits for '
            'acknowledgements)')

    def _end_pass(self) -> None:
        s = self._stream
        if (s.t_ns.size - 1) % s.clock_every:      # the end of each pass is on /clock too
            self._clock_pub.publish(clock_msg(s.end_ns))
        self._log_progress()
        self._sim_done_s += self._pacer.sim_released_s() + s.dt_ns * 1e-9
        if self._pass_index + 1 < self.config.passes:
            self._prepare_pass(self._pass_index + 1)
            return
        self._state = 'finished'
        for pub in self._imu_pubs + [self._odom_pub, self._clock_pub]:
            pub.wait_for_all_acked(Duration(seconds=5.0))
        self.get_logger().info(
            f'done: {self.config.passes} pass(es), {self._published} Imu messages published '
            f'per topic ({len(self._imu_pubs)} topic(s)), achieved real-time factor '
            f'{self.achieved_rtf:.2f} (asked {self.config.real_time_factor:g})')
        self.done = True


def main(args=None) -> int:
    """Run ``bridge_sim_node``; return 0 (done or Ctrl-C), 1 (failure) or 2 (bad config)."""
    return run_node(NODE_NAME, BridgeSimNode, lambda node: drive_qos(node.config.qos_depth),
                    executor_factory=SingleThreadedExecutor, args=args,
                    errors=((ConfigError, 2, 'invalid configuration: '),
                            (DrivebyError, 1, 'simulation failed: ')))


if __name__ == '__main__':
    sys.exit(main())
