"""
vehicle_sensor_node: what the instrumented vehicle's real sensors would publish.

Subscribes ``/bridge_sim/imu`` (ideal specific force) and ``/bridge_sim/odom`` (true
chainage and speed) and publishes ``/vehicle/imu`` and ``/vehicle/odom`` through the
accelerometer and position models, stamped with the sample instants (the input stamps of
the kept samples, so ``use_sim_time`` needs nothing more). The same models with the same
seed give bit-identical output offline (``Accelerometer.process`` on whole arrays).

The input rate is measured from the first ``rate_check_samples`` input stamps (median
interval), or given by ``input_rate_hz`` and then checked against them: a mismatch over 1 %
stops the node with a message (exit code 1). Input gaps (an interval over ``gap_factor``
nominal periods) are logged as warnings; a stamp that does not increase is dropped with a
warning. Sensor parameters (``accelerometer.*``, ``position.*``) can be changed at run time;
the changed model restarts (filter state and random streams).
"""
from dataclasses import dataclass
import sys

from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig, decimation_factor
from vehicle_sensor.errors import ConfigError, RateError, SensorError
from vehicle_sensor.position import PositionConfig, PositionSensor
from vehicle_sensor.ros_convert import imu_msg, odom_msg, stamp_to_ns
from vehicle_sensor.ros_params import check_fields, declare_config, nested, param, watch_config

NODE_NAME = 'vehicle_sensor_node'
RATE_TOLERANCE = 0.01
"""Largest relative difference between a given and the measured input rate."""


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


def sensor_qos(depth: int) -> QoSProfile:
    """Return the QoS of the drive topics: RELIABLE, KEEP_LAST ``depth``."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


class VehicleSensorNode(Node):
    """
    Thin adapter from the simulator's ideal topics to the sensors' topics.

    Construct, then call :meth:`start` with the QoS profile chosen by the caller. Keyword
    arguments go to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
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
        self._first = []            # (t_ns, f) of the first samples, for the rate check
        self._rate_checked = False
        self._last_imu_ns = None
        self._last_odom_ns = None
        self.gaps = 0
        self._imu_pub = None
        self._odom_pub = None
        watch_config(self, VehicleSensorNodeConfig, self._on_config, error_cls=ConfigError,
                     check=self._check_config)

    def start(self, qos: QoSProfile) -> None:
        """Create the publishers and subscriptions with ``qos``."""
        self._imu_pub = self.create_publisher(Imu, '/vehicle/imu', qos)
        self._odom_pub = self.create_publisher(Odometry, '/vehicle/odom', qos)
        self.create_subscription(Imu, '/bridge_sim/imu', self._on_imu, qos)
        self.create_subscription(Odometry, '/bridge_sim/odom', self._on_odom, qos)
        self.get_logger().info(
            f'publishing /vehicle/imu at {self.config.accelerometer.output_rate_hz:g} Hz and '
            f'/vehicle/odom at {self.config.position.rate_hz:g} Hz (seed {self.config.seed})')

    # --- configuration ---

    def _set_rate(self, rate_hz: float) -> None:
        k = decimation_factor(rate_hz, self.config.accelerometer.output_rate_hz)
        self._rate_hz = k * self.config.accelerometer.output_rate_hz
        self._accel = Accelerometer(self.config.accelerometer, self._rate_hz, self.config.seed)

    def _check_config(self, config: VehicleSensorNodeConfig) -> None:
        if self._rate_hz is not None:
            decimation_factor(self._rate_hz, config.accelerometer.output_rate_hz)

    def _on_config(self, config: VehicleSensorNodeConfig) -> None:
        old, self.config = self.config, config
        if config.accelerometer != old.accelerometer and self._rate_hz is not None:
            self._accel = Accelerometer(config.accelerometer, self._rate_hz, config.seed)
            self.get_logger().info('accelerometer reconfigured; its filter and random '
                                   'streams restart')
        if config.position != old.position:
            self._position = PositionSensor(config.position, config.seed)
            self.get_logger().info('position sensor reconfigured; it restarts')

    # --- callbacks ---

    def _on_imu(self, msg: Imu) -> None:
        t_ns = stamp_to_ns(msg.header.stamp)
        prev_ns = self._last_imu_ns
        if prev_ns is not None and t_ns <= prev_ns:
            self.get_logger().warning(
                f'/bridge_sim/imu stamp {t_ns} ns does not follow {prev_ns} ns; sample dropped')
            return
        self._last_imu_ns = t_ns
        f = msg.linear_acceleration.z
        if not self._rate_checked:
            self._first.append((t_ns, f))
            if len(self._first) < self.config.rate_check_samples:
                return
            pending, self._first = self._first, []
            t = np.array([p[0] for p in pending], dtype=np.int64)
            self._check_rate(t)
            for i in range(1, t.size):
                self._check_gap(int(t[i - 1]), int(t[i]))
            self._publish_imu(*self._accel.process(t, [p[1] for p in pending]))
            return
        self._check_gap(prev_ns, t_ns)
        self._publish_imu(*self._accel.process(t_ns, f))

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

    def _check_gap(self, prev_ns: int, t_ns: int) -> None:
        period_ns = 1e9 / self._rate_hz
        if t_ns - prev_ns > self.config.gap_factor * period_ns:
            missing = int(round((t_ns - prev_ns) / period_ns)) - 1
            self.gaps += 1
            self.get_logger().warning(
                f'input gap on /bridge_sim/imu: about {missing} samples missing between '
                f'{prev_ns * 1e-9:.6f} s and {t_ns * 1e-9:.6f} s (gap {self.gaps})')

    def _publish_imu(self, t_out: np.ndarray, f_out: np.ndarray) -> None:
        var = self._accel.config.measurement_variance_m2_s4
        frame = self.config.imu_frame_id
        for t, f in zip(t_out.tolist(), f_out.tolist()):
            self._imu_pub.publish(imu_msg(t, f, frame, var))

    def _on_odom(self, msg: Odometry) -> None:
        t_ns = stamp_to_ns(msg.header.stamp)
        if self._last_odom_ns is not None and t_ns <= self._last_odom_ns:
            self.get_logger().warning(
                f'/bridge_sim/odom stamp {t_ns} ns does not follow {self._last_odom_ns} ns; '
                'sample dropped')
            return
        self._last_odom_ns = t_ns
        t_out, x_out, v_out = self._position.process(
            t_ns, msg.pose.pose.position.x, msg.twist.twist.linear.x)
        pos = self._position.config
        pos_var = 0.0 if pos.ideal else pos.noise_m ** 2
        speed_var = 0.0 if pos.ideal else pos.speed_noise_m_s ** 2
        for t, x, v in zip(t_out.tolist(), x_out.tolist(), v_out.tolist()):
            self._odom_pub.publish(odom_msg(t, x, v, self.config.odom_frame_id,
                                            self.config.child_frame_id, pos_var, speed_var))


def main(args=None) -> int:
    """Run the node until Ctrl-C or an external shutdown; return the exit code."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = VehicleSensorNode()
        node.start(sensor_qos(node.config.qos_depth))
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SensorError as exc:
        logger = node.get_logger() if node is not None else rclpy.logging.get_logger(NODE_NAME)
        logger.fatal(str(exc))
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
