"""
vehicle_sensor_node: what the instrumented vehicle's real sensors would publish.

Subscribes ``/bridge_sim/imu`` (ideal specific force) and ``/bridge_sim/odom`` (true
chainage and speed) and publishes ``/vehicle/imu`` and ``/vehicle/odom`` through the
accelerometer and position models, stamped with the sample instants (the input stamps of
the kept samples, so ``use_sim_time`` needs nothing more). The same models with the same
seed give bit-identical output offline (``Accelerometer.process`` on whole arrays).

Throughput: the subscriptions are raw (a callback only keeps the serialised message), and
every :data:`PROCESS_PERIOD_S` of wall time the samples received since the last time are
decoded at once (:func:`driveby_common.drive_bag.decode_messages`), run through the models
as one chunk (their output does not depend on the chunking) and published as serialised
messages filled into a template (:func:`driveby_common.drive_bag.encode_imu`: the same
bytes rclpy would serialise); the executor is rclpy's EventsExecutor
(:func:`driveby_ros.runtime.make_executor`). Output lags input by up to one period.

The input rate is measured from the first ``rate_check_samples`` input stamps (median
interval), or given by ``input_rate_hz`` and then checked against them: a mismatch over 1 %
stops the node with a message (exit code 1). Input gaps (an interval over ``gap_factor``
nominal periods) are logged as warnings; a stamp that does not increase is dropped with a
warning. Sensor parameters (``accelerometer.*``, ``position.*``) can be changed at run time;
the changed model restarts (filter state and random streams) from the samples received
after the change.
"""
from dataclasses import dataclass
import sys

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu

from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig, decimation_factor
from driveby_common.bag import (
    decode_messages, encode_imu, encode_odometry, IMU_ACCEL_X_COLUMN as _IMU_ACC, IMU_TYPE,
    imu_template, ODOM_CHAINAGE_COLUMN as _ODOM_POS, ODOM_SPEED_COLUMN as _ODOM_VEL, ODOM_TYPE,
    odometry_template)
from driveby_common.errors import DrivebyError
from vehicle_sensor.errors import ConfigError, RateError
from vehicle_sensor.position import PositionConfig, PositionSensor
from driveby_ros.runtime import run_node
from driveby_common.config import check_fields, nested, param
from driveby_ros.params import declare_config, watch_config
from driveby_ros.qos import drive_qos

NODE_NAME = 'vehicle_sensor_node'
RATE_TOLERANCE = 0.01
"""Largest relative difference between a given and the measured input rate."""
PROCESS_PERIOD_S = 0.02
"""Wall-clock period of the processing of the samples received meanwhile, s (a model call
costs about 0.1 ms whatever its size: 20 ms amortise it over 20 samples at 1 kHz and real
time)."""
_IMU_Z = _IMU_ACC + 2
"""Column of ``linear_acceleration.z`` in the float64 block of a decoded Imu."""


@dataclass(frozen=True)
class VehicleSensorNodeConfig:
    """Parameters of ``vehicle_sensor_node`` (YAML: ``config/vehicle_sensor.yaml``)."""

    seed: int = param(0, 'Seed of the sensor models (same seed, same output)', lo=0,
                      read_only=True)
    input_rate_hz: float = param(
        0.0, 'Rate of /bridge_sim/imu in Hz; 0 = measure it from the first stamps (a given '
        'rate is checked against them)', lo=0.0, hi=1.0e6, read_only=True)
    rate_check_samples: int = param(
        20, 'Number of first input samples whose median interval gives the input rate',
        lo=3, hi=100_000, read_only=True)
    gap_factor: float = param(
        1.5, 'An input interval longer than this many nominal periods is logged as a gap',
        lo=1.01, hi=1.0e3)
    qos_depth: int = param(
        1000, 'History depth of the RELIABLE, KEEP_LAST subscriptions and publishers',
        lo=1, hi=1_000_000, read_only=True)
    imu_frame_id: str = param('vehicle_imu', 'frame_id of /vehicle/imu', read_only=True)
    odom_frame_id: str = param('bridge', 'frame_id of /vehicle/odom', read_only=True)
    child_frame_id: str = param('vehicle', 'child_frame_id of /vehicle/odom', read_only=True)
    accelerometer: AccelerometerConfig = nested(AccelerometerConfig, 'Accelerometer model')
    position: PositionConfig = nested(PositionConfig, 'Position sensor model')

    def __post_init__(self):
        check_fields(self, ConfigError)


class VehicleSensorNode(Node):
    """
    Thin adapter from the simulator's ideal topics to the sensors' topics.

    Construct, then call :meth:`start` with the QoS profile chosen by the caller. Keyword
    arguments go to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    Received messages are processed by a timer every :data:`PROCESS_PERIOD_S` (steady
    clock), or at once by :meth:`process_pending`.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.config = declare_config(self, VehicleSensorNodeConfig, error_cls=ConfigError)
        cfg = self.config
        self._rate_hz = None
        self._accel = None
        if cfg.input_rate_hz > 0.0:
            self._set_rate(cfg.input_rate_hz)
        self._position = PositionSensor(cfg.position, cfg.seed)
        self._imu_raw = []          # serialised /bridge_sim/imu messages not processed yet
        self._odom_raw = []
        self._first_t = np.empty(0, np.int64)   # the first samples, for the rate check
        self._first_f = np.empty(0, np.float64)
        self._rate_checked = False
        self._last_imu_ns = None    # last accepted (processed) input stamps
        self._last_odom_ns = None
        self.gaps = 0
        self._imu_pub = None
        self._odom_pub = None
        self._imu_template = None
        self._odom_template = self._make_odom_template()
        watch_config(self, VehicleSensorNodeConfig, self._on_config, error_cls=ConfigError,
                     check=self._check_config)

    def start(self, qos: QoSProfile) -> None:
        """Create the publishers, the raw subscriptions with ``qos`` and the timer."""
        self._imu_pub = self.create_publisher(Imu, '/vehicle/imu', qos)
        self._odom_pub = self.create_publisher(Odometry, '/vehicle/odom', qos)
        self.create_subscription(Imu, '/bridge_sim/imu', self._imu_raw.append, qos, raw=True)
        self.create_subscription(Odometry, '/bridge_sim/odom', self._odom_raw.append, qos,
                                 raw=True)
        self.create_timer(PROCESS_PERIOD_S, self.process_pending,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'publishing /vehicle/imu at {self.config.accelerometer.output_rate_hz:g} Hz and '
            f'/vehicle/odom at {self.config.position.rate_hz:g} Hz (seed {self.config.seed})')

    # --- configuration ---

    def _set_rate(self, rate_hz: float) -> None:
        k = decimation_factor(rate_hz, self.config.accelerometer.output_rate_hz)
        self._rate_hz = k * self.config.accelerometer.output_rate_hz
        self._accel = Accelerometer(self.config.accelerometer, self._rate_hz, self.config.seed)

    def _make_imu_template(self) -> bytes:
        return imu_template(frame_id=self.config.imu_frame_id,
                            noise_var=self._accel.config.measurement_variance_m2_s4)

    def _make_odom_template(self) -> bytes:
        pos = self.config.position
        return odometry_template(
            frame_id=self.config.odom_frame_id, child_frame_id=self.config.child_frame_id,
            position_var=0.0 if pos.ideal else pos.noise_m ** 2,
            speed_var=0.0 if pos.ideal else pos.speed_noise_m_s ** 2)

    def _check_config(self, config: VehicleSensorNodeConfig) -> None:
        if self._rate_hz is not None:
            decimation_factor(self._rate_hz, config.accelerometer.output_rate_hz)

    def _on_config(self, config: VehicleSensorNodeConfig) -> None:
        # what arrived before the change goes through the models it arrived under
        self.process_pending()
        old, self.config = self.config, config
        if config.accelerometer != old.accelerometer and self._rate_hz is not None:
            self._accel = Accelerometer(config.accelerometer, self._rate_hz, config.seed)
            self._imu_template = None
            self.get_logger().info('accelerometer reconfigured; its filter and random '
                                   'streams restart')
        if config.position != old.position:
            self._position = PositionSensor(config.position, config.seed)
            self._odom_template = self._make_odom_template()
            self.get_logger().info('position sensor reconfigured; it restarts')

    # --- processing ---

    def process_pending(self) -> None:
        """Run the messages received since the last call through the models; publish."""
        if self._imu_raw:
            n = len(self._imu_raw)
            datas = self._imu_raw[:n]
            del self._imu_raw[:n]
            self._process_imu(datas)
        if self._odom_raw:
            n = len(self._odom_raw)
            datas = self._odom_raw[:n]
            del self._odom_raw[:n]
            self._process_odom(datas)

    def _accept(self, t: np.ndarray, last_ns, topic: str) -> np.ndarray:
        """Return the mask of stamps after every earlier one; warn about the others."""
        floor = np.iinfo(np.int64).min if last_ns is None else last_ns
        before = np.maximum.accumulate(np.concatenate(([floor], t[:-1])))
        ok = t > before
        if last_ns is None:
            ok[0] = True
        for i in np.flatnonzero(~ok):
            self.get_logger().warning(
                f'{topic} stamp {int(t[i])} ns does not follow {int(before[i])} ns; '
                'sample dropped')
        return ok

    def _process_imu(self, datas: list) -> None:
        t, doubles = decode_messages(IMU_TYPE, datas)
        ok = self._accept(t, self._last_imu_ns, '/bridge_sim/imu')
        if not ok.any():
            return
        t = t[ok]
        f = doubles[ok, _IMU_Z]
        prev_ns = self._last_imu_ns
        self._last_imu_ns = int(t[-1])
        if not self._rate_checked:
            self._first_t = np.concatenate((self._first_t, t))
            self._first_f = np.concatenate((self._first_f, f))
            n_check = self.config.rate_check_samples
            if self._first_t.size < n_check:
                return
            t, f = self._first_t, self._first_f
            self._first_t, self._first_f = self._first_t[:0], self._first_f[:0]
            self._check_rate(t[:n_check])
            prev_ns = None
        self._check_gaps(prev_ns, t)
        self._publish_imu(*self._accel.process(t, f))

    def _check_rate(self, t: np.ndarray) -> None:
        measured_hz = 1e9 / float(np.median(np.diff(t)))
        given = self.config.input_rate_hz
        if given > 0.0 and abs(measured_hz - given) > RATE_TOLERANCE * given:
            msg = (f'input_rate_hz={given:g} Hz but /bridge_sim/imu stamps give '
                   f'{measured_hz:.6g} Hz (median of {t.size - 1} intervals); set '
                   'input_rate_hz to 0.0 to use the measured rate')
            raise RateError(msg)
        if given == 0.0:
            self._set_rate(measured_hz)
            self.get_logger().info(f'input rate measured from stamps: {measured_hz:.6g} Hz; '
                                   f'decimation by {self._accel.decimation}')
        self._rate_checked = True

    def _check_gaps(self, prev_ns, t: np.ndarray) -> None:
        """Log every interval of ``t`` (from ``prev_ns`` if given) over ``gap_factor``."""
        stamps = t if prev_ns is None else np.concatenate(([prev_ns], t))
        period_ns = 1e9 / self._rate_hz
        d = np.diff(stamps)
        for i in np.flatnonzero(d > self.config.gap_factor * period_ns):
            a, b = int(stamps[i]), int(stamps[i + 1])
            missing = int(round((b - a) / period_ns)) - 1
            self.gaps += 1
            self.get_logger().warning(
                f'input gap on /bridge_sim/imu: about {missing} samples missing between '
                f'{a * 1e-9:.6f} s and {b * 1e-9:.6f} s (gap {self.gaps})')

    def _publish_imu(self, t_out: np.ndarray, f_out: np.ndarray) -> None:
        if t_out.size == 0:
            return
        if self._imu_template is None:
            self._imu_template = self._make_imu_template()
        publish = self._imu_pub.publish
        for data in encode_imu(t_out, f_out, template=self._imu_template):
            publish(data)

    def _process_odom(self, datas: list) -> None:
        t, doubles = decode_messages(ODOM_TYPE, datas)
        ok = self._accept(t, self._last_odom_ns, '/bridge_sim/odom')
        if not ok.any():
            return
        t = t[ok]
        self._last_odom_ns = int(t[-1])
        t_out, x_out, v_out = self._position.process(t, doubles[ok, _ODOM_POS],
                                                     doubles[ok, _ODOM_VEL])
        if t_out.size == 0:
            return
        publish = self._odom_pub.publish
        for data in encode_odometry(t_out, x_out, v_out, template=self._odom_template):
            publish(data)


def main(args=None) -> int:
    """Run the node until Ctrl-C or an external shutdown; return the exit code."""
    return run_node(NODE_NAME, VehicleSensorNode,
                    lambda node: drive_qos(node.config.qos_depth), args=args,
                    errors=((DrivebyError, 1, ''),))


if __name__ == '__main__':
    sys.exit(main())
