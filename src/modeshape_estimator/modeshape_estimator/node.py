"""
modeshape_estimator_node: live mode-shape estimation from the vehicle's accelerometers.

Subscribes ``/vehicle/imu`` (``sensor_msgs/Imu``: the specific force's three axes; the
vertical is the measured gravity direction, see :mod:`modeshape_estimator.passage`) and
``/vehicle/odom`` (``nav_msgs/Odometry`` in frame ``bridge``: chainage, speed) - remap them
for a real vehicle - RELIABLE: KEEP_ALL with ``backpressure`` (the simulator or ``play``
waits while this node lags: nothing is lost, the chain slows down; a full worker queue makes
the feed wait too), else KEEP_LAST ``qos_depth`` (a source that cannot wait: what is lost
shows as gaps in the passage). How far the input is behind the node's clock is on
diagnostics (``input_lag_s``) and warned over ``lag_warn_s``. Samples are cut into passages
by :class:`~modeshape_estimator.passage.LiveStream` (a stamp jumping back - a new drive, a bag
played again - starts a new stream, logged once); each complete passage is estimated on an
:class:`~modeshape_estimator.worker.EstimationWorker` thread (the executor keeps receiving
meanwhile; a passage it cannot take is reported, never dropped silently) with
:func:`~modeshape_estimator.pipeline.estimate`, and published:

- ``~/result`` (``std_msgs/String``, JSON ``modeshape_estimator/result/v1``; RELIABLE,
  TRANSIENT_LOCAL, depth 1: a late subscriber gets the last result);
- ``~/mode_shapes`` (``visualization_msgs/MarkerArray``, TRANSIENT_LOCAL): one LINE_STRIP
  per mode in frame ``bridge``, x = chainage, z = ``shape_scale_m`` x shape;
- ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) every ``diagnostics_period_s``:
  state, passage progress, passages done, the last error.

With ``output_dir`` set, each complete passage gets a folder
``<output_dir>/passage_<NNN>/`` holding ``input_bag/`` (the raw messages of the passage as
received, written *before* estimating, so nothing is lost if estimation fails),
``result.json``, ``shapes.png`` and ``spectrum.png``. An output folder that cannot be
written is reported on ``/diagnostics`` and in the log; the node keeps estimating
(:class:`~modeshape_estimator.outputs.PassageOutputs`).

With ``vehicle`` naming a two-axle vehicle with named accelerometers (a vehicle YAML file
as for ``replay --vehicle``, or ``scenario:<name or YAML path>``), the node subscribes every
``/vehicle/NAME/imu`` of it (the QoS of the main one), keeps their messages for the span of
the open passage, and estimates each complete passage with
:func:`~modeshape_estimator.vehicles.from_record.passage_estimate` - the function ``replay``
calls - from all of them; passages are cut on the first body accelerometer's stream, or on
``/vehicle/imu`` when that is remapped (:mod:`modeshape_estimator.vehicles.live`). A stream
missing from a passage, or one that stops, gives the single-sensor estimate with a warning
naming it; ``/diagnostics`` says which estimate was made (``two_axle_estimate``,
``two_axle_missing_streams``) beside each mode's trust, fit figures and unloaded frequency.

A drive that ends (no IMU sample for ``idle_flush_s`` of wall time) closes the open
passage, so the last crossing of a recording is estimated without waiting for a next one.
``max_passages`` > 0 makes the node exit (code 0) after that many complete passages.
"""
from __future__ import annotations

from driveby_common.kinds import StrEnum
import math
import sys
import threading
import time
from typing import Mapping, NamedTuple, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from modeshape_estimator import events
from modeshape_estimator.errors import ConfigError, EstimatorError
from modeshape_estimator.node_config import (build_reference, EstimatorNodeConfig,
                                             mode_trust_values)
from modeshape_estimator.outputs import PassageOutputs, raw_window, RawLog
from modeshape_estimator.passage import LiveStream, Passage, PassageBuffer
from modeshape_estimator.pipeline import EstimatorConfig, estimate, make_passage_buffer
from modeshape_estimator.vehicles import live
from modeshape_estimator.vehicles.from_record import passage_estimate
from modeshape_estimator.worker import EstimationWorker
from driveby_common import drive_bag  # noqa: F401  (tests patch drive_bag.record_passage here)
from driveby_common.bag.topics import imu_stream_topic, IMU_TYPE
from driveby_ros.convert import odom_sample, stamp_to_ns
from driveby_ros.runtime import run_node
from driveby_ros.params import declare_config, watch_config
from driveby_ros.pacing import input_lag
from driveby_ros.qos import input_qos, latched_qos

__all__ = ['build_reference', 'EstimatorNodeConfig', 'main', 'mode_trust_values',
           'ModeShapeEstimatorNode', 'shape_markers']

NODE_NAME = 'modeshape_estimator_node'
SUBMIT_WAIT_S = 60.0
"""With back-pressure, longest wait of the feed for a place in a full worker queue, s."""
MODE_COLOURS = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
                (0.58, 0.4, 0.74), (0.55, 0.34, 0.29))


def shape_markers(result, *, frame_id: str = 'bridge', scale_m: float = 1.0,
                  stamp=None) -> MarkerArray:
    """Return one LINE_STRIP marker per mode: x = chainage, z = ``scale_m`` x shape."""
    array = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    clear.header.frame_id = frame_id
    array.markers.append(clear)
    for k, mode in enumerate(result.modes):
        m = Marker()
        m.header.frame_id = frame_id
        if stamp is not None:
            m.header.stamp = stamp
        m.ns = 'mode_shapes'
        m.id = int(mode.mode)
        m.type = Marker.LINE_STRIP
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = 0.05
        r, g, b = MODE_COLOURS[k % len(MODE_COLOURS)]
        m.color = ColorRGBA(r=r, g=g, b=b, a=1.0)
        m.text = f'mode {mode.mode}: {mode.frequency_hz:.3f} Hz'
        m.points = [Point(x=float(x), y=0.0, z=float(scale_m * s))
                    for x, s in zip(mode.positions_m, mode.shape)
                    if s is not None and np.isfinite(s)]
        array.markers.append(m)
    return array


#: Period of the log lines of repeated per-sample problems (the count is in diagnostics), s.
THROTTLE_S = 5.0


class NodeState(StrEnum):
    """What the node is doing (the diagnostics ``state`` names the passage too)."""

    WAITING = 'waiting for data'
    ESTIMATING = 'estimating passage'


class Job(NamedTuple):
    """One passage for the worker, with the settings it was cut under."""

    passage: Passage
    raw: Optional[tuple]            # (imu, odom, extra) raw messages of the record, or None
    windows: Optional[Mapping]      # two-axle vehicle: topic -> raw messages of the passage
    estimator_config: EstimatorConfig
    node_config: EstimatorNodeConfig
    reference: object


def imu_xyz(msg: Imu) -> Tuple[int, Tuple[float, float, float]]:
    """
    Return the stamp and the three-axis specific force of one Imu message.

    Parameters
    ----------
    msg : sensor_msgs.msg.Imu
        The message.

    Returns
    -------
    (int, (float, float, float))
        Header stamp (ns) and ``linear_acceleration`` x, y, z (m/s^2); a horizontal axis
        that is not finite (not measured by a one-axis sensor) is 0, a non-finite z is kept
        (the sample is then dropped as a bad one).

    """
    a = msg.linear_acceleration
    x, y = float(a.x), float(a.y)
    return stamp_to_ns(msg.header.stamp), (x if math.isfinite(x) else 0.0,
                                           y if math.isfinite(y) else 0.0, float(a.z))


class ModeShapeEstimatorNode(Node):
    """
    Thin adapter: messages -> LiveStream -> worker (estimate) -> result topics and files.

    Construct, then call :meth:`start` with the QoS of the drive topics; stop with
    :meth:`close`. ``done`` turns True after ``max_passages`` complete passages.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.estimator_config = declare_config(self, EstimatorConfig, error_cls=ConfigError)
        self.config = declare_config(self, EstimatorNodeConfig, error_cls=ConfigError)
        # a change is refused (with the reason) when its reference cannot be built
        watch_config(self, EstimatorConfig, self._on_estimator_config, error_cls=ConfigError,
                     check=lambda c: build_reference(self.config.reference, c))
        watch_config(self, EstimatorNodeConfig, self._on_node_config, error_cls=ConfigError,
                     check=lambda c: build_reference(c.reference, self.estimator_config))
        self.reference = build_reference(self.config.reference, self.estimator_config)
        self.vehicle, vehicle_note = live.live_vehicle(self.config.vehicle,
                                                       error_cls=ConfigError)
        self._imu_topic = self.resolve_topic_name(live.DEFAULT_IMU_TOPIC)
        if self.vehicle is not None:    # cut on its first body accelerometer (vehicles.live)
            self._imu_topic = live.main_topic(self.vehicle, self._imu_topic)
        # diagnostics keys of the last estimate: (two-axle estimate, per-mode trust), one
        # tuple so that the diagnostics timer never sees one passage's half of them
        self._passage_diag = ({}, {})
        self.done = False
        self._lock = threading.Lock()
        self._stream = LiveStream(self._new_buffer)
        self._imu_in, self._odom_in = [], []
        self._raw_imu, self._raw_odom = RawLog(), RawLog()
        extra = [imu_stream_topic(name) for name in self.config.record_accelerometers if name]
        extra += self.vehicle.topics if self.vehicle is not None else []
        self._raw_extra = {t: RawLog() for t in dict.fromkeys(extra) if t != self._imu_topic}
        self._last_imu_wall = None
        self._worker = EstimationWorker(self._process, on_failure=self._job_failed,
                                        on_dropped=self._job_dropped, on_done=self._job_done,
                                        warm_up=events.warm_up)
        self._state = NodeState.WAITING.value
        self._completed = 0
        self._last_error = ''
        self._last_warning = vehicle_note or ''
        self._samples_in = 0
        self._lag_s = None
        self._outputs = PassageOutputs(self.config.output_dir,
                                       log_error=self.get_logger().error)

    # --- set-up ---

    def _new_buffer(self) -> PassageBuffer:
        return make_passage_buffer(self.estimator_config, source='live')

    @property
    def _buffer(self) -> PassageBuffer:
        return self._stream.buffer

    @property
    def _estimated(self) -> int:
        """Passages the worker finished (estimated or failed)."""
        return self._worker.processed

    @property
    def _output_error(self) -> str:
        return self._outputs.error

    @property
    def _keep_raw(self) -> bool:
        """Raw IMU messages are kept: to record them, or for a two-axle estimate."""
        return bool(self.config.output_dir) or self.vehicle is not None

    def start(self, qos: QoSProfile) -> None:
        """Create publishers, subscriptions (raw, to record them as received) and timers."""
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._result_pub = self.create_publisher(String, '~/result', latched_qos())
        self._marker_pub = self.create_publisher(MarkerArray, '~/mode_shapes', latched_qos())
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._imu_sub = self.create_subscription(Imu, self._imu_topic, self._on_imu, qos,
                                                 raw=True)
        self._odom_sub = self.create_subscription(Odometry, '/vehicle/odom', self._on_odom,
                                                  qos, raw=True)
        self._extra_subs = [self.create_subscription(Imu, topic, self._recorder(log), qos,
                                                     raw=True)
                            for topic, log in self._raw_extra.items()]
        self.create_timer(self.config.feed_period_s, self._feed, clock=steady)
        self.create_timer(self.config.diagnostics_period_s, self._publish_diagnostics,
                          clock=steady)
        self._worker.start()
        self.get_logger().info(
            f'estimating modes {self._modes_text()} of a {self.estimator_config.bridge_length_m:g}'
            f' m bridge from {self._imu_sub.topic_name} and {self._odom_sub.topic_name}'
            + (f' with the two-axle model of {len(self.vehicle.topics)} accelerometers '
               f'({", ".join(self.vehicle.topics)})' if self.vehicle is not None else '')
            + (f'; writing to {self.config.output_dir}' if self.config.output_dir else ''))
        if self._last_warning:
            self.get_logger().warning(self._last_warning)

    def _modes_text(self) -> str:
        modes = getattr(self.estimator_config, 'modes', None)
        return str(tuple(modes) if isinstance(modes, (list, tuple)) else modes)

    def _on_estimator_config(self, config) -> None:
        with self._lock:
            old, self.estimator_config = self.estimator_config, config
            if config.bridge_length_m != old.bridge_length_m or config.passage != old.passage:
                self._stream.reset()
                self.get_logger().info('passage settings changed; passage buffer restarted')
            self.reference = build_reference(self.config.reference, config)

    def _on_node_config(self, config: EstimatorNodeConfig) -> None:
        old, self.config = self.config, config
        if config.reference != old.reference:
            self.reference = build_reference(config.reference, self.estimator_config)
        if config.output_dir != old.output_dir:
            self._outputs = PassageOutputs(config.output_dir, log_error=self.get_logger().error)

    # --- receiving ---

    def _recv_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_imu(self, data: bytes) -> None:
        t_ns, f = imu_xyz(deserialize_message(data, Imu))
        self._imu_in.append((t_ns, f))
        self._last_imu_wall = time.monotonic()
        if self._keep_raw:
            self._raw_imu.append(self._recv_ns(), data, t_ns)

    def _recorder(self, log: RawLog):
        """Return the callback that keeps a further accelerometer's messages for the bag."""
        def on_message(data: bytes) -> None:
            if self._keep_raw:
                log.append(self._recv_ns(), data, stamp_to_ns(
                    deserialize_message(data, Imu).header.stamp))
        return on_message

    def _on_odom(self, data: bytes) -> None:
        t_ns, x, v = odom_sample(deserialize_message(data, Odometry))
        self._odom_in.append((t_ns, x, v))
        if self.config.output_dir:
            self._raw_odom.append(self._recv_ns(), data, t_ns)

    def _feed(self) -> None:
        imu, self._imu_in = self._imu_in, []
        odom, self._odom_in = self._odom_in, []
        with self._lock:
            got = self._hand_over(imu, odom)
            idle = (self._last_imu_wall is not None
                    and time.monotonic() - self._last_imu_wall > self.config.idle_flush_s)
            if idle and self._buffer.holds_crossing:
                self.get_logger().info(f'no IMU sample for {self.config.idle_flush_s:g} s: '
                                       'drive ended, closing the open passage')
                flushed = self._stream.flush()
                got = (got[0] + flushed.passages, got[1] + flushed.epochs)
                self._last_imu_wall = None
        if imu:
            self._check_lag(imu[-1][0])
        for passage, epoch in zip(*got):
            self._dispatch(passage, self._stream.restarts - epoch)
        self._trim_raw()

    def _check_lag(self, newest_ns: int) -> None:
        lag_s, warning = input_lag(self._recv_ns(), newest_ns, self.config.lag_warn_s)
        self._lag_s = lag_s
        if warning:
            self.get_logger().warning(warning, throttle_duration_sec=THROTTLE_S)

    def _hand_over(self, imu, odom):
        """Hand the received samples to the stream; return (passages, epochs)."""
        batch = {}
        if odom:
            o = np.array([s[1:] for s in odom], dtype=np.float64)
            batch['odom'] = (np.array([s[0] for s in odom], dtype=np.int64), o[:, 0], o[:, 1])
        if imu:
            batch['imu'] = (np.array([s[0] for s in imu], dtype=np.int64),
                            np.array([s[1] for s in imu], dtype=np.float64))
        try:
            res = self._stream.feed(**batch)
        except EstimatorError as exc:
            self._error(f'{len(odom)} odometry and {len(imu)} IMU sample(s) rejected: {exc}',
                        throttle=True)
            return [], []
        self._samples_in += len(imu)
        for restart in res.restarts:
            self._warn(restart.text)
        if res.dropped:
            self.get_logger().warning(
                f'{self._stream.dropped} sample(s) dropped so far (stamps out of order, or '
                f'left over from before a restart)', throttle_duration_sec=THROTTLE_S)
        return res.passages, res.epochs

    def _trim_raw(self) -> None:
        logs = (self._raw_imu, self._raw_odom, *self._raw_extra.values())
        if not self._keep_raw:
            for log in logs:
                log.clear()
            return
        last = self._raw_imu.last_stamp_ns()
        if self._buffer.state in ('on', 'after', 'partial') or last is None:
            return
        margin_s = self._buffer.config.max_margin_s
        keep_from = last - int((margin_s + 1.0) * 1e9)
        for log in logs:
            log.trim_before(keep_from)

    def _dispatch(self, passage: Passage, age: int = 0) -> None:
        """Hand a complete passage to the worker (``age``: streams since it was cut)."""
        if not passage.ok:
            self._warn(f'passage {passage.index} {passage.status}'
                       f'{" (" + passage.problem + ")" if passage.problem else ""}: '
                       f'{passage.reason or "not estimated"}')
            return
        raw = windows = None
        if self._keep_raw:
            t0, t1 = raw_window(passage)
            imu = self._raw_imu.window(t0, t1, epoch=self._raw_imu.epoch - age)
            extra = [(topic, IMU_TYPE, log.window(t0, t1, epoch=log.epoch - age))
                     for topic, log in self._raw_extra.items()]
            if self.config.output_dir:
                raw = (imu, self._raw_odom.window(t0, t1, epoch=self._raw_odom.epoch - age),
                       extra)
            if self.vehicle is not None:
                got = {self._imu_topic: imu, **{t: w for t, _, w in extra}}
                windows = {t: got.get(t, []) for t in self.vehicle.topics}
        self._completed += 1
        self.get_logger().info(
            f'passage {passage.index}: {passage.samples} samples on the bridge at '
            f'{passage.fs_hz:g} Hz, speed {passage.speed_mean_m_s:.3f} m/s'
            f'{" (reverse)" if passage.direction == "reverse" else ""}; estimating')
        wait_s = SUBMIT_WAIT_S if self.config.backpressure else 0.0
        if self._worker.submit(Job(passage, raw, windows, self.estimator_config, self.config,
                                   self.reference), wait_s=wait_s):
            self._state = f'{NodeState.ESTIMATING} {passage.index}'

    # --- estimating (worker thread) ---

    def _process(self, job: Job) -> None:
        passage, node_cfg = job.passage, job.node_config
        self._state = f'{NodeState.ESTIMATING} {passage.index}'
        outputs = self._outputs
        folder = outputs.passage_dir(passage.index) if node_cfg.output_dir else None
        if folder is not None and job.raw is not None:
            outputs.write_input(folder, job.raw[0], job.raw[1],
                                imu_topic=self._imu_sub.topic_name,
                                odom_topic=self._odom_sub.topic_name,
                                storage=node_cfg.bag_storage, extra=job.raw[2])
        result, two_axle = self._estimate(job)
        self._passage_diag = (self._passage_diag[0] if two_axle is None else two_axle,
                              mode_trust_values(result))
        self._last_error = ''       # this passage is estimated: an older error is history
        self._result_pub.publish(String(data=result.to_json()))
        self._marker_pub.publish(shape_markers(result, frame_id=node_cfg.marker_frame_id,
                                               scale_m=node_cfg.shape_scale_m,
                                               stamp=self.get_clock().now().to_msg()))
        summary = ', '.join(
            f'mode {m.mode} {m.frequency_hz:.3f} Hz'
            + (f' MAC {m.mac:.4f}' if m.mac is not None else '') for m in result.modes)
        self.get_logger().info(f'passage {passage.index}: {summary or "no modes"}')
        for w in result.warnings:
            self._last_warning = str(w)
            self.get_logger().warning(f'passage {passage.index}: {w}')
        if folder is not None:      # each file written beside its name, then renamed
            outputs.write_result(folder, result)

    def _estimate(self, job: Job):
        """
        Estimate one passage: the two-axle model (as replay) or the single sensor.

        Returns the result and the two-axle diagnostics keys (None for a single-sensor
        vehicle).
        """
        if job.windows is None:
            return estimate(job.passage, job.estimator_config, job.reference), None
        streams = live.imu_streams(job.windows)
        result = passage_estimate(job.passage, streams, self.vehicle, job.estimator_config,
                                  job.reference)
        return result, live.two_axle_values(result, self.vehicle, streams)

    def _job_failed(self, job: Optional[Job], text: str) -> None:
        if job is None:         # the warm-up
            self.get_logger().warning(f'step-fit kernel {text}: the first passage with '
                                      f'traffic events may be slow')
            return
        self._error(f'passage {job.passage.index}: {text}')

    def _job_dropped(self, job: Job, text: str) -> None:
        self._warn(f'passage {job.passage.index}: {text}')

    def _job_done(self, job: Job) -> None:
        if self._worker.queued == 0:
            self._state = NodeState.WAITING.value
        if job.node_config.max_passages and self._estimated >= job.node_config.max_passages:
            self.done = True

    def _error(self, text: str, *, throttle: bool = False) -> None:
        self._last_error = text
        if throttle:
            self.get_logger().error(text, throttle_duration_sec=THROTTLE_S)
        else:
            self.get_logger().error(text)

    def _warn(self, text: str) -> None:
        self._last_warning = text
        self.get_logger().warning(text)

    # --- diagnostics ---

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: passage'
        status.hardware_id = 'vehicle'
        with self._lock:
            buf_state = self._buffer.state
            progress = self._buffer.progress()
            buffered = self._buffer.buffered_samples
        if self._last_error or self._output_error:
            status.level = DiagnosticStatus.ERROR
            status.message = self._last_error or self._output_error
        elif self._last_warning:
            status.level = DiagnosticStatus.WARN
            status.message = self._last_warning
        else:
            status.level = DiagnosticStatus.OK
            status.message = self._state
        values = {
            'state': self._state,
            'vehicle': str(buf_state),
            'progress_percent': '' if progress is None else f'{100.0 * progress:.1f}',
            'buffered_samples': str(buffered),
            'samples_received': str(self._samples_in),
            'input_lag_s': '' if self._lag_s is None else f'{self._lag_s:.2f}',
            'passages_complete': str(self._completed),
            'passages_estimated': str(self._estimated),
            'passages_not_estimated': str(self._worker.reported),
            'passages_queued': str(self._worker.queued),
            'stream_restarts': str(self._stream.restarts),
            'samples_dropped': str(self._stream.dropped),
            'last_error': self._last_error,
            'output_error': self._output_error,
            'last_warning': self._last_warning,
        }
        two_axle, trust = self._passage_diag
        values.update(two_axle)
        values.update(trust)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the worker (queued passages run, or are reported) and flush latched topics."""
        self._worker.close(timeout_s=timeout_s)
        if self.context.ok():       # after Ctrl-C the context is already shut down
            for pub in (self._result_pub, self._marker_pub):
                pub.wait_for_all_acked(Duration(seconds=timeout_s))


def _finished(node):
    node._publish_diagnostics()
    node.get_logger().info(f'{node.config.max_passages} passage(s) done; exiting')


def _close(node):
    if node._worker.alive:
        node.close()


def subscription_qos(node: ModeShapeEstimatorNode) -> QoSProfile:
    """Return the QoS of the node's drive subscriptions (``backpressure``, ``qos_depth``)."""
    return input_qos(node.config.qos_depth, backpressure=node.config.backpressure)


def main(args=None) -> int:
    """Run the node; return 0 (Ctrl-C, or max_passages reached), 1 (failure), 2 (config)."""
    return run_node(NODE_NAME, ModeShapeEstimatorNode, subscription_qos, args=args,
                    on_done=_finished, on_close=_close,
                    errors=((ConfigError, 2, 'invalid configuration: '),
                            (EstimatorError, 1, '')))


if __name__ == '__main__':
    sys.exit(main())
