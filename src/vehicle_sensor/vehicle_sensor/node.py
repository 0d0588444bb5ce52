"""
vehicle_sensor_node: what the instrumented vehicle's real sensors would publish.

Subscribes the simulator's ideal topics and publishes what the sensors report, stamped with
the sample instants (the input stamps of the kept samples, so ``use_sim_time`` needs nothing
more): for each accelerometer of ``accelerometers`` one stream ``/bridge_sim/NAME/imu`` ->
``/vehicle/NAME/imu`` (frame ``NAME``, its own model with seed ``seed + index``); the single
sensor (``['']``, the default) keeps ``/bridge_sim/imu`` -> ``/vehicle/imu`` (frame
``imu_frame_id``); and ``/bridge_sim/odom`` -> ``/vehicle/odom`` through the position model.
The same models with the same seeds give bit-identical output offline (``simulate``).

Throughput: the subscriptions are raw (a callback only keeps the serialised message); every
:data:`PROCESS_PERIOD_S` of wall time the samples received meanwhile are decoded at once, run
through the models as one chunk (their output does not depend on the chunking) and queued as
serialised messages; a :data:`PUBLISH_PERIOD_S` tick publishes the queue spread evenly over
the next period (:class:`driveby_ros.pacing.Spreader`), so each sample leaves close to its
own time, not in bursts a best-effort reader of depth 5 would lose. Output lags input by up
to two processing periods. Processing and publishing run on a thread of their own
(:class:`driveby_ros.pacing.TickThread`); the executor runs the input callbacks and the
parameter services.

Flow control: each publisher keeps at most half its history unacknowledged
(:class:`driveby_ros.pacing.AckGate`): a reliable reader that stops acknowledging (its
process stalled or busy) holds the output back in this node's queue, with a throttled
warning, instead of being overrun by the writer's history; the queue drains once it
acknowledges. With ``backpressure`` (the simulator or ``play`` is the source, which waits
for its readers) the inputs are KEEP_ALL (:func:`driveby_ros.qos.input_qos`) and, while
the output queue holds half a history, the input callbacks wait
(:class:`driveby_ros.pacing.Valve`): the input readers fill, stop acknowledging, and the
source waits in turn, so a slow reader of this node's output slows the whole chain down
and nothing is lost or piled up here. Without it (a real vehicle does not wait) the input
queue is sized in time (``queue_s``, or ``qos_depth`` samples) and its losses are measured.

Stream checks (:class:`vehicle_sensor.stream_monitor.StreamMonitor`): the input rate is
measured from the first ``rate_check_samples`` stamps (or given and checked: a mismatch over
1 % stops the node, exit code 1); gaps are logged (throttled) with the samples lost, and the
totals at every stream end; reordered stamps are dropped (throttled warning); a stamp going
back by more than ``jump_back_s`` starts a new stream (one log line): the models restart as
for a new drive, so a drive played twice gives the same output twice. The input's lag behind
the node's clock (``/clock`` with ``use_sim_time``) is watched: over ``lag_warn_s`` a
throttled warning says how far behind. Sensor parameters can be changed at run time; the
changed model restarts (filter state and random streams) from the samples received after.
"""
from dataclasses import dataclass
import math
import sys
import threading
import time
from typing import Optional, Tuple

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu

from driveby_common.bag import (
    decode_messages, encode_imu, encode_odometry, IMU_ACCEL_X_COLUMN as _IMU_ACC, IMU_TYPE,
    imu_template, ODOM_CHAINAGE_COLUMN as _ODOM_POS, ODOM_SPEED_COLUMN as _ODOM_VEL, ODOM_TYPE,
    odometry_template)
from driveby_common.config import check_fields, nested, param
from driveby_common.errors import DrivebyError
from driveby_ros.pacing import AckGate, input_lag, Spreader, TickThread, Valve
from driveby_ros.params import declare_config, watch_config
from driveby_ros.qos import drive_qos, input_qos
from driveby_ros.runtime import run_node
from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig, decimation_factor
from vehicle_sensor.errors import ConfigError
from vehicle_sensor.position import PositionConfig, PositionSensor
from vehicle_sensor.sensor_topics import (check_sensor_names, imu_topic, SENSOR_PREFIX,
                                          TRUTH_PREFIX)
from vehicle_sensor.stream_monitor import JUMP_BACK_S, RATE_TOLERANCE, StreamMonitor

NODE_NAME = 'vehicle_sensor_node'
__all__ = ['RATE_TOLERANCE', 'VehicleSensorNode', 'VehicleSensorNodeConfig', 'main']
PROCESS_PERIOD_S = 0.02
"""Wall-clock period of the processing of the samples received meanwhile, s (a model call
costs about 0.1 ms whatever its size: 20 ms amortise it over 20 samples at 1 kHz)."""
PUBLISH_PERIOD_S = 0.001
"""Wall-clock period of the publishing tick, s (one sample per tick at 1 kHz, real time)."""
THROTTLE_S = 5.0
"""Shortest interval between two repeated warnings of one kind, s."""
HOLD_WAIT_S = 0.5
"""Longest wait of an input callback for the output to drain (back-pressure), s; then one
more message is taken, so that the executor still serves the parameter services and a
shutdown while a reader is stalled for good."""
_IMU_Z = _IMU_ACC + 2
"""Column of ``linear_acceleration.z`` in the float64 block of a decoded Imu."""


@dataclass(frozen=True)
class VehicleSensorNodeConfig:
    """Parameters of ``vehicle_sensor_node`` (YAML: ``config/vehicle_sensor.yaml``)."""

    seed: int = param(0, 'Seed of the sensor models (same seed, same output); accelerometer '
                      'k of accelerometers uses seed + k', lo=0, read_only=True)
    accelerometers: Tuple[str, ...] = param(
        ('',), "Names of the vehicle's accelerometers, one stream each: /bridge_sim/NAME/imu "
        "-> /vehicle/NAME/imu (frame_id NAME); [''] = the single sensor, /bridge_sim/imu -> "
        '/vehicle/imu', read_only=True)
    input_rate_hz: float = param(
        0.0, 'Rate of /bridge_sim/imu in Hz; 0 = measure it from the first stamps (a given '
        'rate is checked against them)', lo=0.0, hi=1.0e6, read_only=True)
    rate_check_samples: int = param(
        20, 'Number of first input samples whose median interval gives the input rate',
        lo=3, hi=100_000, read_only=True)
    gap_factor: float = param(
        1.5, 'An input interval longer than this many nominal periods is logged as a gap',
        lo=1.01, hi=1.0e3)
    jump_back_s: float = param(
        JUMP_BACK_S, 'An input stamp this many s before the newest one starts a new stream '
        '(models restart); a smaller step back drops the sample as out of order',
        lo=1e-6, hi=1.0e6, read_only=True)
    lag_warn_s: float = param(
        0.5, "Warn (throttled) when the newest input stamp is this many s behind the node's "
        'clock', lo=0.0, hi=1.0e6)
    qos_depth: int = param(
        5000, 'History depth of the RELIABLE, KEEP_LAST subscriptions and publishers (when '
        'queue_s is 0)', lo=1, hi=1_000_000, read_only=True)
    queue_s: float = param(
        0.0, 'History depth in seconds of input: depth = queue_s x input_rate_hz (needs '
        'input_rate_hz > 0; for a driver that cannot slow down); 0 = use qos_depth',
        lo=0.0, hi=3600.0, read_only=True)
    backpressure: bool = param(
        True, 'The source waits for its readers (simulator, play): KEEP_ALL inputs, and the '
        'input waits while a reader holds the output back, so the source slows down and '
        'nothing is lost; false = a source that cannot wait (a real vehicle): KEEP_LAST '
        'inputs of depth qos_depth or queue_s, losses measured and reported',
        read_only=True)
    imu_frame_id: str = param('vehicle_imu', 'frame_id of /vehicle/imu (single sensor)',
                              read_only=True)
    odom_frame_id: str = param('bridge', 'frame_id of /vehicle/odom', read_only=True)
    child_frame_id: str = param('vehicle', 'child_frame_id of /vehicle/odom', read_only=True)
    accelerometer: AccelerometerConfig = nested(AccelerometerConfig, 'Accelerometer model')
    position: PositionConfig = nested(PositionConfig, 'Position sensor model')

    def __post_init__(self):
        check_fields(self, ConfigError)
        check_sensor_names(self.accelerometers)
        if self.queue_s > 0.0 and self.input_rate_hz <= 0.0:
            msg = (f'queue_s={self.queue_s:g} needs input_rate_hz > 0 (given '
                   f'{self.input_rate_hz:g}): the depth is queue_s x input_rate_hz')
            raise ConfigError(msg)

    @property
    def depth(self) -> int:
        """History depth of the topics (from ``queue_s`` or ``qos_depth``)."""
        if self.queue_s > 0.0:
            return max(1, math.ceil(self.queue_s * self.input_rate_hz))
        return self.qos_depth


class _Output:
    """A publisher with its queue of serialised messages, spread and ack-gated."""

    def __init__(self, pub, depth: int):
        self.pub = pub
        self.queue = []
        self.ready = 0          # released by the spreader, not published yet
        self.pushed_at = -math.inf
        self.spread = Spreader(PROCESS_PERIOD_S)
        self.gate = AckGate([pub], max(1, depth // 2))

    def push(self, datas, now: float) -> None:
        # over the time since the last push: the output keeps the input's pace
        span = min(max(now - self.pushed_at, 0.5 * PROCESS_PERIOD_S), 2.0 * PROCESS_PERIOD_S)
        self.pushed_at = now
        self.queue.extend(datas)
        self.spread.push(len(datas), now, span)

    def publish_due(self, now: float) -> int:
        """Publish what is due; return the queue length while a reader holds it back."""
        # look before publishing: what went out a tick ago had time to be acknowledged
        if self.gate.in_flight and not self.gate.poll(0.0) and (
                self.gate.in_flight >= self.gate.window):
            return len(self.queue)
        self.ready += self.spread.due(now)
        n = min(self.ready, len(self.queue), self.gate.limit() - self.gate.sent)
        for data in self.queue[:n]:
            self.pub.publish(data)
        del self.queue[:n]
        self.ready -= n
        self.gate.published(n)
        return 0

    def flush(self) -> None:
        self.publish_due(math.inf)


class _ImuStream:
    """One accelerometer: input topic, monitor, model, output."""

    def __init__(self, node, index: int, name: str):
        cfg = node.config
        self.index = index
        self.name = name
        self.in_topic = imu_topic(TRUTH_PREFIX, name)
        self.out_topic = imu_topic(SENSOR_PREFIX, name)
        self.frame_id = name or cfg.imu_frame_id
        self.seed = cfg.seed + index
        self.raw = []
        self.monitor = StreamMonitor(rate_hz=cfg.input_rate_hz,
                                     check_samples=cfg.rate_check_samples,
                                     gap_factor=cfg.gap_factor, jump_back_s=cfg.jump_back_s,
                                     name=self.in_topic)
        self.accel = None
        self.rate_hz = None
        self.template = None
        self.pending = (np.empty(0, np.int64), np.empty(0, np.float64))
        self.out = None
        if cfg.input_rate_hz > 0.0:
            self.set_rate(cfg, cfg.input_rate_hz)

    def set_rate(self, cfg: VehicleSensorNodeConfig, rate_hz: float) -> None:
        k = decimation_factor(rate_hz, cfg.accelerometer.output_rate_hz)
        self.rate_hz = k * cfg.accelerometer.output_rate_hz
        self.reset(cfg)

    def reset(self, cfg: VehicleSensorNodeConfig) -> None:
        """Restart the model (filter state, random streams) at the same rate."""
        if self.rate_hz is not None:
            self.accel = Accelerometer(cfg.accelerometer, self.rate_hz, self.seed)
        self.template = None


class VehicleSensorNode(Node):
    """
    Thin adapter from the simulator's ideal topics to the sensors' topics.

    Construct, then call :meth:`start` with the QoS profile chosen by the caller. Keyword
    arguments go to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    Received messages are processed every :data:`PROCESS_PERIOD_S` (steady clock), or at
    once by :meth:`process_pending`; :meth:`flush` publishes every queued output at once.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.config = declare_config(self, VehicleSensorNodeConfig, error_cls=ConfigError)
        cfg = self.config
        self.streams = [_ImuStream(self, k, name) for k, name in enumerate(cfg.accelerometers)]
        self._position = PositionSensor(cfg.position, cfg.seed)
        self._odom_raw = []
        self._odom_monitor = StreamMonitor(check_samples=3, gap_factor=cfg.gap_factor,
                                           jump_back_s=cfg.jump_back_s, name='/bridge_sim/odom')
        self.gaps = 0
        """Input gaps on the Imu streams so far (all streams and accelerometers)."""
        self.lag_s = 0.0
        """Newest input stamp's lag behind the node's clock at the last processing, s."""
        self._odom_out = None
        self._odom_template = self._make_odom_template()
        self._processed_at = 0.0
        self._lock = threading.RLock()      # processing state: tick thread and executor
        self._valve = None
        self._thread = None
        watch_config(self, VehicleSensorNodeConfig, self._on_config, error_cls=ConfigError,
                     check=self._check_config)

    def start(self, qos: QoSProfile, in_qos: Optional[QoSProfile] = None) -> None:
        """
        Create the publishers (``qos``), the raw subscriptions and the publishing thread.

        Parameters
        ----------
        qos : rclpy.qos.QoSProfile
            QoS of the publishers (RELIABLE, KEEP_LAST: the ack gates need a history).
        in_qos : rclpy.qos.QoSProfile, optional
            QoS of the subscriptions; default :func:`driveby_ros.qos.input_qos` of
            ``qos.depth`` and the ``backpressure`` parameter.

        """
        cfg = self.config
        if in_qos is None:
            in_qos = input_qos(qos.depth, backpressure=cfg.backpressure)
        if cfg.backpressure:
            self._valve = Valve(max(1, qos.depth // 2))
        for s in self.streams:
            s.out = _Output(self.create_publisher(Imu, s.out_topic, qos), qos.depth)
            self.create_subscription(Imu, s.in_topic, self._receiver(s.raw), in_qos,
                                     raw=True)
        self._odom_out = _Output(self.create_publisher(Odometry, '/vehicle/odom', qos),
                                 qos.depth)
        self.create_subscription(Odometry, '/bridge_sim/odom', self._receiver(self._odom_raw),
                                 in_qos, raw=True)
        self._thread = TickThread(self._tick, period_s=PUBLISH_PERIOD_S,
                                  name='vehicle_sensor_publisher')
        self.create_timer(0.05, self._thread.check,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._thread.start()
        topics = ', '.join(s.out_topic for s in self.streams)
        self.get_logger().info(
            f'publishing {topics} at {cfg.accelerometer.output_rate_hz:g} Hz and '
            f'/vehicle/odom at {cfg.position.rate_hz:g} Hz (seed {cfg.seed}, '
            f'queue depth {qos.depth}, input '
            + ('KEEP_ALL, back-pressure to the source)' if cfg.backpressure else
               f'KEEP_LAST {in_qos.depth})'))

    def _receiver(self, raw: list):
        """Return the callback that keeps an input message (waiting while output is held)."""
        valve = self._valve
        if valve is None:
            return raw.append

        def on_message(data: bytes) -> None:
            valve.wait(HOLD_WAIT_S)
            raw.append(data)
        return on_message

    def destroy_node(self) -> None:
        """Stop the publishing thread, then destroy the node."""
        if self._thread is not None:
            self._thread.stop()
        if self._valve is not None:
            self._valve.update(0)           # an input callback still waiting returns
        super().destroy_node()

    # --- configuration ---

    def _make_imu_template(self, s: _ImuStream) -> bytes:
        return imu_template(frame_id=s.frame_id,
                            noise_var=s.accel.config.measurement_variance_m2_s4)

    def _make_odom_template(self) -> bytes:
        pos = self.config.position
        return odometry_template(
            frame_id=self.config.odom_frame_id, child_frame_id=self.config.child_frame_id,
            position_var=0.0 if pos.ideal else pos.noise_m ** 2,
            speed_var=0.0 if pos.ideal else pos.speed_noise_m_s ** 2)

    def _check_config(self, config: VehicleSensorNodeConfig) -> None:
        for s in self.streams:
            if s.rate_hz is not None:
                decimation_factor(s.rate_hz, config.accelerometer.output_rate_hz)

    def _on_config(self, config: VehicleSensorNodeConfig) -> None:
        with self._lock:
            # what arrived before the change goes through the models it arrived under
            self.process_pending()
            old, self.config = self.config, config
            for s in self.streams:
                s.monitor.gap_factor = config.gap_factor
            if config.accelerometer != old.accelerometer:
                for s in self.streams:
                    if s.rate_hz is not None:
                        s.set_rate(config, s.rate_hz)
                self.get_logger().info('accelerometer reconfigured; its filter and random '
                                       'streams restart')
            if config.position != old.position:
                self._position = PositionSensor(config.position, config.seed)
                self._odom_template = self._make_odom_template()
                self.get_logger().info('position sensor reconfigured; it restarts')

    # --- processing ---

    def _tick(self) -> None:
        with self._lock:
            now = time.monotonic()
            if now - self._processed_at >= PROCESS_PERIOD_S:
                self._processed_at = now
                self.process_pending()
            held = max(out.publish_due(now) for out in self._outputs())
            if self._valve is not None:
                self._valve.update(max(len(out.queue) for out in self._outputs()))
        if held:
            self.get_logger().warning(
                f'a reliable subscriber of the sensor topics is behind: {held} messages held '
                'back until it acknowledges (the output lags; nothing is dropped'
                + ('; the input waits, so the source slows down)' if self._valve else ')'),
                throttle_duration_sec=THROTTLE_S)

    def _outputs(self):
        return [s.out for s in self.streams] + [self._odom_out]

    def flush(self) -> None:
        """Publish every queued output message now."""
        with self._lock:
            for out in self._outputs():
                out.flush()

    def process_pending(self) -> None:
        """Run the messages received since the last call through the models; queue them."""
        with self._lock:
            self._process_received()

    def _process_received(self) -> None:
        now = time.monotonic()
        newest = None
        for s in self.streams:
            if s.raw:
                datas = s.raw[:]
                del s.raw[:len(datas)]
                self._process_imu(s, datas, now)
                newest = s.monitor.last_ns
        if self._odom_raw:
            datas = self._odom_raw[:]
            del self._odom_raw[:len(datas)]
            self._process_odom(datas, now)
        if newest is not None:
            self._check_lag(newest)

    def _check_lag(self, newest_ns: int) -> None:
        lag_s, warning = input_lag(self.get_clock().now().nanoseconds, newest_ns,
                                   self.config.lag_warn_s)
        if lag_s is not None:
            self.lag_s = lag_s
        if warning:
            self.get_logger().warning(warning, throttle_duration_sec=THROTTLE_S)

    def _report(self, monitor: StreamMonitor, check, *, count_gaps: bool) -> None:
        log = self.get_logger()
        for t_ns, before_ns in check.dropped[:1]:
            log.warning(f'{monitor.name} stamp {t_ns} ns does not follow {before_ns} ns; '
                        f'sample dropped ({monitor.dropped} in this stream)',
                        throttle_duration_sec=THROTTLE_S)
        for gap in check.gaps[-1:]:
            log.warning(
                f'input gap on {monitor.name}: about {gap.missing} samples missing between '
                f'{gap.start_ns * 1e-9:.6f} s and {gap.end_ns * 1e-9:.6f} s '
                f'({monitor.gap_count} gap(s), {monitor.lost} samples lost in this stream)',
                throttle_duration_sec=THROTTLE_S)
        if count_gaps:
            self.gaps += len(check.gaps)

    def _restart(self, monitor: StreamMonitor, ended: str) -> None:
        self.get_logger().warning(
            f'{monitor.name}: stamp went back by more than {self.config.jump_back_s:g} s: a '
            f'new stream (number {monitor.streams}); the models restart. The stream before: '
            f'{ended}')

    def _segments(self, monitor: StreamMonitor, t: np.ndarray, on_restart, *,
                  count_gaps: bool):
        """Yield ``(indices kept, check)`` per run of ``t`` up to a time jump back."""
        start = 0
        while start < t.size:
            ended = monitor.summary()
            check = monitor.check(t[start:])
            if check.restarted:
                self._restart(monitor, ended)
                on_restart()
            self._report(monitor, check, count_gaps=count_gaps)
            yield np.flatnonzero(check.keep) + start, check
            start += check.stop

    def _restart_imu(self, s: _ImuStream) -> None:
        s.pending = s.pending[0][:0], s.pending[1][:0]
        if self.config.input_rate_hz > 0.0:
            s.reset(self.config)
        else:
            s.rate_hz = s.accel = None

    def _process_imu(self, s: _ImuStream, datas: list, now: float) -> None:
        t, doubles = decode_messages(IMU_TYPE, datas)
        f = doubles[:, _IMU_Z]
        for keep, check in self._segments(s.monitor, t, lambda: self._restart_imu(s),
                                          count_gaps=True):
            tk, fk = t[keep], f[keep]
            if s.monitor.rate_hz is None or check.measured_hz is not None:
                tk = np.concatenate((s.pending[0], tk))
                fk = np.concatenate((s.pending[1], fk))
                s.pending = tk[:0], fk[:0]
                if s.monitor.rate_hz is None:
                    s.pending = tk, fk
                    continue
                if self.config.input_rate_hz == 0.0:
                    s.set_rate(self.config, check.measured_hz)
                self.get_logger().info(
                    f'{s.in_topic}: input rate measured from stamps: '
                    f'{check.measured_hz:.6g} Hz; decimation by {s.accel.decimation}')
            self._queue_imu(s, *s.accel.process(tk, fk), now)

    def _queue_imu(self, s: _ImuStream, t_out: np.ndarray, f_out: np.ndarray,
                   now: float) -> None:
        if t_out.size == 0:
            return
        if s.template is None:
            s.template = self._make_imu_template(s)
        s.out.push(encode_imu(t_out, f_out, template=s.template), now)

    def _process_odom(self, datas: list, now: float) -> None:
        t, doubles = decode_messages(ODOM_TYPE, datas)

        def restart():
            self._position = PositionSensor(self.config.position, self.config.seed)
        for keep, _check in self._segments(self._odom_monitor, t, restart, count_gaps=False):
            t_out, x_out, v_out = self._position.process(t[keep], doubles[keep, _ODOM_POS],
                                                         doubles[keep, _ODOM_VEL])
            if t_out.size:
                self._odom_out.push(encode_odometry(t_out, x_out, v_out,
                                                    template=self._odom_template), now)

    def report(self) -> None:
        """Log the totals of the input streams (samples, gaps, losses) and of the holds."""
        for monitor in [s.monitor for s in self.streams] + [self._odom_monitor]:
            if monitor.streams:
                self.get_logger().info(f'input {monitor.summary()}')
        if self._valve is not None and self._valve.holds:
            self.get_logger().info(
                f'input held {self._valve.holds} time(s), {self._valve.held_s:.1f} s in '
                'total, while a reader of the output was behind (back-pressure)')


def main(args=None) -> int:
    """Run the node until Ctrl-C or an external shutdown; return the exit code."""
    return run_node(NODE_NAME, VehicleSensorNode,
                    lambda node: drive_qos(node.config.depth), args=args,
                    errors=((DrivebyError, 1, ''),),
                    on_close=lambda node: node.report())


if __name__ == '__main__':
    sys.exit(main())
