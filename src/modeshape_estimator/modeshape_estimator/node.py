"""
modeshape_estimator_node: live mode-shape estimation from one vehicle accelerometer.

Subscribes ``/vehicle/imu`` (``sensor_msgs/Imu``: vertical specific force) and
``/vehicle/odom`` (``nav_msgs/Odometry`` in frame ``bridge``: chainage, speed) - remap them
for a real vehicle - with RELIABLE, KEEP_LAST ``qos_depth``. Samples are cut into passages
by :class:`~modeshape_estimator.passage.PassageBuffer`; each complete passage is estimated
on a worker thread (the executor keeps receiving meanwhile) with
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
written is reported on ``/diagnostics`` and in the log; the node keeps estimating.

A drive that ends (no IMU sample for ``idle_flush_s`` of wall time) closes the open
passage, so the last crossing of a recording is estimated without waiting for a next one.
``max_passages`` > 0 makes the node exit (code 0) after that many complete passages.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import os
from pathlib import Path
import queue
import sys
import threading
import time
import traceback
from typing import Optional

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

from bridge_sim.errors import BridgeSimError
from modeshape_estimator import events
from modeshape_estimator.errors import ConfigError, EstimatorError
from modeshape_estimator.passage import PassageBuffer
from modeshape_estimator.pipeline import EstimatorConfig, estimate, make_passage_buffer
from modeshape_estimator.reference import fe_reference, simply_supported_reference
from driveby_common import drive_bag
from driveby_ros.convert import imu_sample, odom_sample
from driveby_ros.runtime import run_node
from driveby_common.config import check_fields, param
from driveby_ros.params import declare_config, watch_config
from driveby_ros.qos import drive_qos, latched_qos

NODE_NAME = 'modeshape_estimator_node'
MODE_COLOURS = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
                (0.58, 0.4, 0.74), (0.55, 0.34, 0.29))


@dataclass(frozen=True)
class EstimatorNodeConfig:
    """Parameters of the node itself (the estimator's own are ``EstimatorConfig``)."""

    reference: str = param(
        'simply_supported', 'Reference shapes for MAC: none, simply_supported (sin n pi x / L) '
        'or scenario:<name or YAML path> (FE modes of a bridge_sim scenario)')
    output_dir: str = param('', 'Folder for per-passage outputs (input bag, result.json, '
                            'shapes.png, spectrum.png); empty = write nothing')
    qos_depth: int = param(2000, 'History depth of the RELIABLE, KEEP_LAST subscriptions',
                           lo=1, hi=1_000_000, read_only=True)
    max_passages: int = param(0, 'Exit after this many complete passages (0 = run forever)',
                              lo=0, hi=1_000_000)
    idle_flush_s: float = param(3.0, 'Wall-clock seconds without IMU samples after which the '
                                'drive counts as ended and an open passage is closed',
                                lo=0.1, hi=3600.0)
    feed_period_s: float = param(0.05, 'Wall-clock period of handing received samples to the '
                                 'passage buffer, s', lo=0.001, hi=10.0, read_only=True)
    diagnostics_period_s: float = param(1.0, 'Period of /diagnostics, wall-clock s',
                                        lo=0.05, hi=3600.0, read_only=True)
    shape_scale_m: float = param(1.0, 'Height in m of a unit mode shape on ~/mode_shapes',
                                 lo=1e-6, hi=1e6)
    marker_frame_id: str = param('bridge', 'frame_id of ~/mode_shapes', read_only=True)
    bag_storage: str = param('mcap', 'Storage of the recorded passage bags',
                             choices=('mcap', 'sqlite3'))

    def __post_init__(self):
        check_fields(self, ConfigError)
        kind = self.reference.split(':', 1)[0]
        if kind not in ('none', 'simply_supported', 'scenario') or (
                kind == 'scenario' and not self.reference[len('scenario:'):]):
            msg = (f'reference={self.reference!r} must be none, simply_supported or '
                   'scenario:<name or YAML path>')
            raise ConfigError(msg)


def build_reference(spec: str, estimator_config):
    """Return the ``reference`` argument of ``estimate`` for a ``reference`` parameter."""
    if spec == 'none':
        return None
    if spec == 'simply_supported':
        return simply_supported_reference(estimator_config.bridge_length_m,
                                          estimator_config.modes)
    try:
        return fe_reference(spec[len('scenario:'):], estimator_config.modes)
    except BridgeSimError as exc:
        msg = f'reference={spec!r}: {exc}'
        raise ConfigError(msg) from exc


def mode_trust_values(result) -> dict:
    """Diagnostics key/values of the per-mode trust of a result (``mode<k>_...``)."""
    values = {}
    for m in result.modes:
        trust = m.trust or {}
        values[f'mode{m.mode}_frequency_hz'] = f'{m.frequency_hz:.4f}'
        values[f'mode{m.mode}_trusted'] = '' if m.trusted is None else str(bool(m.trusted))
        snr = trust.get('snr_db')
        values[f'mode{m.mode}_snr_db'] = '' if snr is None else f'{snr:.1f}'
        values[f'mode{m.mode}_trust_reason'] = str(trust.get('reason', ''))
    return values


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


def _atomic(path: Path, write) -> None:
    """Call ``write(tmp)`` on a hidden file beside ``path``, then rename it to ``path``."""
    tmp = path.with_name(f'.{path.stem}.tmp{os.getpid()}{path.suffix}')
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class _RawLog:
    """Raw (receive stamp, CDR bytes, sample stamp) messages of one topic, trimmed by stamp."""

    def __init__(self):
        self.items = deque()

    def append(self, recv_ns: int, data: bytes, t_ns: int) -> None:
        self.items.append((recv_ns, data, t_ns))

    def window(self, t0_ns: int, t1_ns: int) -> list:
        return [(r, d) for r, d, t in self.items if t0_ns <= t <= t1_ns]

    def trim_before(self, t_ns: int) -> None:
        while self.items and self.items[0][2] < t_ns:
            self.items.popleft()


class ModeShapeEstimatorNode(Node):
    """
    Thin adapter: messages -> PassageBuffer -> estimate() -> result topics and files.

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
        self.done = False
        self._lock = threading.Lock()
        self._buffer = self._new_buffer()
        self._imu_in = []
        self._odom_in = []
        self._raw_imu = _RawLog()
        self._raw_odom = _RawLog()
        self._last_imu_wall = None
        self._jobs = queue.Queue()
        self._worker = threading.Thread(target=self._work, name='estimator-worker',
                                        daemon=True)
        self._state = 'waiting for data'
        self._completed = 0
        self._estimated = 0
        self._last_error = ''
        self._last_warning = ''
        self._mode_trust = {}       # diagnostics keys of the last result's per-mode trust
        self._output_error = ''
        self._samples_in = 0
        self._check_output_dir()

    # --- set-up ---

    def _new_buffer(self) -> PassageBuffer:
        return make_passage_buffer(self.estimator_config, source='live')

    def start(self, qos: QoSProfile) -> None:
        """Create publishers, subscriptions (raw, to record them as received) and timers."""
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._result_pub = self.create_publisher(String, '~/result', latched_qos())
        self._marker_pub = self.create_publisher(MarkerArray, '~/mode_shapes', latched_qos())
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._imu_sub = self.create_subscription(Imu, '/vehicle/imu', self._on_imu, qos,
                                                 raw=True)
        self._odom_sub = self.create_subscription(Odometry, '/vehicle/odom', self._on_odom,
                                                  qos, raw=True)
        self.create_timer(self.config.feed_period_s, self._feed, clock=steady)
        self.create_timer(self.config.diagnostics_period_s, self._publish_diagnostics,
                          clock=steady)
        self._worker.start()
        self.get_logger().info(
            f'estimating modes {self._modes_text()} of a {self.estimator_config.bridge_length_m:g}'
            f' m bridge from {self._imu_sub.topic_name} and {self._odom_sub.topic_name}'
            + (f'; writing to {self.config.output_dir}' if self.config.output_dir else ''))

    def _modes_text(self) -> str:
        modes = getattr(self.estimator_config, 'modes', None)
        return str(tuple(modes) if isinstance(modes, (list, tuple)) else modes)

    def _check_output_dir(self) -> None:
        if not self.config.output_dir:
            self._output_error = ''
            return
        try:
            Path(self.config.output_dir).mkdir(parents=True, exist_ok=True)
            probe = Path(self.config.output_dir) / f'.write_test_{os.getpid()}'
            probe.write_text('')
            probe.unlink()
            self._output_error = ''
        except OSError as exc:
            self._output_error = (f'output_dir {self.config.output_dir!r} is not writable '
                                  f'({exc}); results are only published')
            self.get_logger().error(self._output_error)

    def _on_estimator_config(self, config) -> None:
        with self._lock:
            old, self.estimator_config = self.estimator_config, config
            if config.bridge_length_m != old.bridge_length_m or config.passage != old.passage:
                self._buffer = self._new_buffer()
                self.get_logger().info('passage settings changed; passage buffer restarted')
            self.reference = build_reference(self.config.reference, config)

    def _on_node_config(self, config: EstimatorNodeConfig) -> None:
        old, self.config = self.config, config
        if config.reference != old.reference:
            self.reference = build_reference(config.reference, self.estimator_config)
        if config.output_dir != old.output_dir:
            self._check_output_dir()

    # --- receiving ---

    def _recv_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_imu(self, data: bytes) -> None:
        t_ns, f = imu_sample(deserialize_message(data, Imu))
        self._imu_in.append((t_ns, f))
        self._last_imu_wall = time.monotonic()
        if self.config.output_dir:
            self._raw_imu.append(self._recv_ns(), data, t_ns)

    def _on_odom(self, data: bytes) -> None:
        t_ns, x, v = odom_sample(deserialize_message(data, Odometry))
        self._odom_in.append((t_ns, x, v))
        if self.config.output_dir:
            self._raw_odom.append(self._recv_ns(), data, t_ns)

    def _feed(self) -> None:
        imu, self._imu_in = self._imu_in, []
        odom, self._odom_in = self._odom_in, []
        passages = []
        with self._lock:
            buffer = self._buffer
            if odom:
                o = np.array(odom, dtype=np.float64)
                t = np.array([s[0] for s in odom], dtype=np.int64)
                try:
                    passages += buffer.add_odom(t, o[:, 1], o[:, 2])
                except EstimatorError as exc:       # e.g. stamps going backwards
                    self._error(f'{len(odom)} odometry sample(s) rejected: {exc}')
            if imu:
                t = np.array([s[0] for s in imu], dtype=np.int64)
                f = np.array([s[1] for s in imu], dtype=np.float64)
                try:
                    passages += buffer.add_imu(t, f)
                    self._samples_in += len(imu)
                except EstimatorError as exc:
                    self._error(f'{len(imu)} IMU sample(s) rejected: {exc}')
            idle = (self._last_imu_wall is not None
                    and time.monotonic() - self._last_imu_wall > self.config.idle_flush_s)
            if idle and buffer.state in ('on', 'after', 'partial'):
                self.get_logger().info(f'no IMU sample for {self.config.idle_flush_s:g} s: '
                                       'drive ended, closing the open passage')
                passages += buffer.finish()
                self._buffer = self._new_buffer()
                self._last_imu_wall = None
        for passage in passages:
            self._dispatch(passage)
        self._trim_raw()

    def _trim_raw(self) -> None:
        if not self.config.output_dir:
            self._raw_imu.items.clear()
            self._raw_odom.items.clear()
            return
        if self._buffer.state in ('on', 'after', 'partial') or not self._raw_imu.items:
            return
        margin_s = getattr(getattr(self._buffer, 'config', None), 'max_margin_s', 30.0)
        keep_from = self._raw_imu.items[-1][2] - int((margin_s + 1.0) * 1e9)
        self._raw_imu.trim_before(keep_from)
        self._raw_odom.trim_before(keep_from)

    def _dispatch(self, passage) -> None:
        if not passage.ok:
            text = (f'passage {passage.index} {passage.status}'
                    f'{" (" + passage.problem + ")" if passage.problem else ""}: '
                    f'{passage.reason or "not estimated"}')
            self._last_warning = text
            self.get_logger().warning(text)
            return
        raw = None
        if self.config.output_dir:
            t1 = passage.t0_ns + int(round((passage.accel_m_s2.size - 1) / passage.fs_hz * 1e9))
            raw = (self._raw_imu.window(passage.t0_ns, t1),
                   self._raw_odom.window(passage.t0_ns, t1))
        self._completed += 1
        self._state = f'estimating passage {passage.index}'
        self.get_logger().info(
            f'passage {passage.index}: {passage.samples} samples on the bridge at '
            f'{passage.fs_hz:g} Hz, speed {passage.speed_mean_m_s:.3f} m/s; estimating')
        self._jobs.put((passage, raw, self.estimator_config, self.config, self.reference))

    # --- estimating (worker thread) ---

    def _work(self) -> None:
        try:
            # the step fit's kernel: compiled or loaded from the cache now, not on the first
            # traffic passage
            events.warm_up()
        except Exception as exc:  # noqa: B902 - the numpy path still runs; say why
            self.get_logger().warning(f'step-fit kernel warm-up failed ({exc}): the first '
                                      f'passage with traffic events may be slow')
        while True:
            job = self._jobs.get()
            if job is None:
                return
            passage, raw, est_cfg, node_cfg, reference = job
            try:
                self._process(passage, raw, est_cfg, node_cfg, reference)
            except EstimatorError as exc:
                self._error(f'passage {passage.index}: estimation failed: {exc}')
            except Exception as exc:  # noqa: B902 - a bug: report it loudly, keep receiving
                self._error(f'passage {passage.index}: unexpected {type(exc).__name__}: '
                            f'{exc}\n{traceback.format_exc()}')
            finally:
                self._estimated += 1
                self._state = 'waiting for data'
                if node_cfg.max_passages and self._estimated >= node_cfg.max_passages:
                    self.done = True

    def _passage_dir(self, node_cfg, passage) -> Optional[Path]:
        if not node_cfg.output_dir:
            return None
        if self._output_error:      # retry: a full disk may have been cleared meanwhile
            self._check_output_dir()
            if self._output_error:
                return None
        folder = Path(node_cfg.output_dir) / f'passage_{passage.index:03d}'
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self._output_error = f'cannot create {folder}: {exc}'
            self.get_logger().error(self._output_error)
            return None
        return folder

    def _write(self, what: str, fn) -> None:
        try:
            fn()
        except (OSError, EstimatorError, drive_bag.DriveBagError) as exc:
            self._output_error = f'{what} not written: {exc}'
            self.get_logger().error(self._output_error)

    def _process(self, passage, raw, est_cfg, node_cfg, reference) -> None:
        folder = self._passage_dir(node_cfg, passage)
        if folder is not None and raw is not None:
            self._write('input bag', lambda: drive_bag.record_passage(
                folder / 'input_bag', raw[0], raw[1], imu_topic=self._imu_sub.topic_name,
                odom_topic=self._odom_sub.topic_name, storage=node_cfg.bag_storage,
                overwrite=True))
        result = estimate(passage, est_cfg, reference)
        self._last_error = ''       # this passage is estimated: an older error is history
        text = result.to_json()
        self._result_pub.publish(String(data=text))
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
        self._mode_trust = mode_trust_values(result)
        if folder is not None:      # each file written beside its name, then renamed
            self._write('result.json', lambda: _atomic(
                folder / 'result.json',
                lambda tmp: tmp.write_text(result.to_json(indent=2) + '\n')))
            from modeshape_estimator import plots
            self._write('shapes.png', lambda: _atomic(
                folder / 'shapes.png', lambda tmp: plots.plot_shapes(result, tmp)))
            self._write('spectrum.png', lambda: _atomic(
                folder / 'spectrum.png', lambda tmp: plots.plot_spectrum(result, tmp)))

    def _error(self, text: str) -> None:
        self._last_error = text
        self.get_logger().error(text)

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
            'vehicle': buf_state,
            'progress_percent': '' if progress is None else f'{100.0 * progress:.1f}',
            'buffered_samples': str(buffered),
            'samples_received': str(self._samples_in),
            'passages_complete': str(self._completed),
            'passages_estimated': str(self._estimated),
            'last_error': self._last_error,
            'output_error': self._output_error,
            'last_warning': self._last_warning,
        }
        values.update(self._mode_trust)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the worker thread (after the job in hand) and flush the latched topics."""
        self._jobs.put(None)
        self._worker.join(timeout=timeout_s)
        if self.context.ok():       # after Ctrl-C the context is already shut down
            for pub in (self._result_pub, self._marker_pub):
                pub.wait_for_all_acked(Duration(seconds=timeout_s))


def _finished(node):
    node._publish_diagnostics()
    node.get_logger().info(f'{node.config.max_passages} passage(s) done; exiting')


def _close(node):
    if node._worker.is_alive():
        node.close()


def main(args=None) -> int:
    """Run the node; return 0 (Ctrl-C, or max_passages reached), 1 (failure), 2 (config)."""
    return run_node(NODE_NAME, ModeShapeEstimatorNode,
                    lambda node: drive_qos(node.config.qos_depth), args=args,
                    on_done=_finished, on_close=_close,
                    errors=((ConfigError, 2, 'invalid configuration: '),
                            (EstimatorError, 1, '')))


if __name__ == '__main__':
    sys.exit(main())
