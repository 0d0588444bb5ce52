"""
Single-axis (vertical) accelerometer model of the instrumented vehicle.

Convention: input and output are the *specific force* along the sensor's z axis (up), in
m/s^2: +9.81 at rest, as a real accelerometer reports. Range and noise figures given in g or
micro-g use standard gravity ``G0_M_S2`` = 9.80665 m/s^2 for the unit only.

Signal chain, in this order, for an input sampled at ``input_rate_hz``:

1. anti-alias low-pass (Butterworth, causal, SOS, state carried between calls; started at
   the steady state of the first input sample so a constant 1 g does not ring) at
   ``anti_alias_cutoff_ratio * output_rate_hz``; skipped only when ``ideal`` and the input
   and output rates are equal (then output == input exactly);
2. decimation by the integer k = input rate / output rate: input samples 0, k, 2k, ...
   (counted from the first sample ever processed) are kept, at their own stamps;
3. scale-factor error, constant bias, bias random walk, white noise (one-sided density
   ``noise_density_ug_rthz``; per-sample standard deviation density * sqrt(output rate / 2));
4. saturation at +/- ``range_g`` and quantisation with ``resolution_bits`` over the full
   span 2 * range (codes -2^(b-1) .. 2^(b-1)-1, so the largest positive output is
   range - step);
5. dropouts: with ``dropout_probability`` per output sample a burst of
   ``dropout_burst_samples`` consecutive output samples is lost (absent from the output).

Named presets (:data:`PRESETS`, :meth:`AccelerometerConfig.preset`, and the parameter files
``driveby_bringup/config/sensor_<name>.yaml``): ``mems``, the defaults, a good MEMS sensor
(ADXL355 class, 25 ug/sqrt(Hz)); ``seismic``, a force-balance accelerometer of the class used
for structural and strong-motion monitoring (0.1 ug/sqrt(Hz), +/-2 g, 24-bit digitiser).

``ideal: true`` turns steps 3-5 off. Each random stream (noise, bias walk, dropouts) has its
own generator and draws exactly one number per kept input sample, so the output does not
depend on how the input is split into calls of :meth:`Accelerometer.process`.
"""
import dataclasses
from dataclasses import dataclass
import math
from typing import Any, Tuple

import numpy as np
from scipy import signal

from vehicle_sensor.errors import ConfigError, StreamError
from driveby_common.config import check_fields, DictConfig, param

try:
    # The compiled kernel behind scipy.signal.sosfilt. Calling it directly saves ~35 us of
    # argument handling per call, which matters when the node filters one sample at a time;
    # it is the same code, so results are bit-identical to sosfilt (tested).
    from scipy.signal._sosfilt import _sosfilt as _sosfilt_kernel
except ImportError:  # pragma: no cover - a SciPy without it: use the public function
    _sosfilt_kernel = None

G0_M_S2 = 9.80665
"""Standard gravity, m/s^2: the unit behind g and micro-g figures."""

_STREAM_KEY = 0xACC
"""Mixed into the seed so the accelerometer's streams differ from the position sensor's."""


@dataclass(frozen=True)
class AccelerometerConfig(DictConfig):
    """
    Accelerometer parameters; defaults describe a good MEMS sensor (ADXL355 class).

    Build with keywords, :meth:`from_dict` (YAML) or from ROS parameters
    (``driveby_ros.params.declare_config``); validated on construction.
    """

    error_cls = ConfigError

    ideal: bool = param(
        False, 'Turn every fault off (noise, bias, scale error, saturation, quantisation, '
        'dropouts); the anti-alias filter stays when the rates differ')
    output_rate_hz: float = param(
        1000.0, 'Output data rate in Hz; the input rate must be an integer multiple of it',
        lo=1.0, hi=1.0e6)
    anti_alias_cutoff_ratio: float = param(
        0.25, 'Anti-alias low-pass -3 dB cut-off as a fraction of the output rate',
        lo=0.01, hi=0.45)
    anti_alias_order: int = param(
        8, 'Order of the Butterworth anti-alias low-pass', lo=1, hi=16)
    noise_density_ug_rthz: float = param(
        25.0, 'White noise density in micro-g per sqrt(Hz) (one-sided)', lo=0.0, hi=1.0e6)
    bias_ug: float = param(
        500.0, 'Constant bias (zero-g offset left after calibration) in micro-g',
        lo=-1.0e6, hi=1.0e6)
    bias_walk_ug_rts: float = param(
        2.0, 'Bias random walk in micro-g per sqrt(s): bias std grows as this * sqrt(t)',
        lo=0.0, hi=1.0e6)
    scale_factor_error: float = param(
        0.001, 'Scale-factor error as a fraction (output = (1 + error) * input)',
        lo=-0.5, hi=0.5)
    range_g: float = param(
        2.0, 'Measurement range +/- in g (of the total specific force, gravity included)',
        lo=0.01, hi=1.0e4)
    resolution_bits: int = param(
        20, 'ADC resolution over the full span 2 * range; 0 = no quantisation', lo=0, hi=48)
    dropout_probability: float = param(
        0.0, 'Probability per output sample that a dropout burst starts', lo=0.0, hi=1.0)
    dropout_burst_samples: int = param(
        1, 'Length of a dropout burst in output samples', lo=1, hi=1_000_000)

    def __post_init__(self):
        check_fields(self, ConfigError)

    @property
    def range_m_s2(self) -> float:
        """Saturation limit +/- in m/s^2."""
        return self.range_g * G0_M_S2

    @property
    def quantisation_step_m_s2(self) -> float:
        """ADC step in m/s^2 (0 without quantisation or when ideal)."""
        if self.ideal or self.resolution_bits == 0:
            return 0.0
        return 2.0 * self.range_m_s2 / 2.0 ** self.resolution_bits

    @property
    def noise_std_m_s2(self) -> float:
        """Return the standard deviation of the white noise per output sample, m/s^2."""
        if self.ideal:
            return 0.0
        density = self.noise_density_ug_rthz * 1e-6 * G0_M_S2
        return density * math.sqrt(self.output_rate_hz / 2.0)

    @property
    def measurement_variance_m2_s4(self) -> float:
        """Variance of one output sample about the filtered truth: noise + quantisation."""
        return self.noise_std_m_s2 ** 2 + self.quantisation_step_m_s2 ** 2 / 12.0

    def replace(self, **changes: Any) -> 'AccelerometerConfig':
        """Return a copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def preset(cls, name: str, **changes: Any) -> 'AccelerometerConfig':
        """
        Return the configuration of a named sensor, with some fields changed.

        Parameters
        ----------
        name : str
            A key of :data:`PRESETS` (``'mems'``, ``'seismic'``): the sensor class.
        **changes
            Fields to change from the preset (validated).

        Returns
        -------
        AccelerometerConfig

        Raises
        ------
        ConfigError
            For an unknown name or a bad field.

        """
        if name not in PRESETS:
            msg = f'accelerometer preset {name!r} is not one of {", ".join(PRESETS)}'
            raise ConfigError(msg)
        return cls(**{**PRESETS[name], **changes})


PRESETS = {
    # ADXL355-class MEMS: the defaults of AccelerometerConfig
    'mems': {},
    # force-balance (servo) accelerometer, seismic grade: 0.1 ug/sqrt(Hz) self-noise, +/-2 g
    # full scale, 24-bit digitiser, zero offset and drift of a calibrated, temperature-stable
    # servo sensor, 0.05 % scale-factor error
    'seismic': {'noise_density_ug_rthz': 0.1, 'bias_ug': 50.0, 'bias_walk_ug_rts': 0.1,
                'scale_factor_error': 0.0005, 'range_g': 2.0, 'resolution_bits': 24},
}
"""Named accelerometer presets: fields that differ from :class:`AccelerometerConfig`'s."""


def decimation_factor(input_rate_hz: float, output_rate_hz: float) -> int:
    """
    Return the integer k = input rate / output rate, or raise :class:`ConfigError`.

    The ratio may differ from an integer by 1e-4 relative (rates measured from ns stamps).
    """
    if not (math.isfinite(input_rate_hz) and input_rate_hz > 0):
        msg = f'input_rate_hz={input_rate_hz!r} must be a positive finite number'
        raise ConfigError(msg)
    ratio = input_rate_hz / output_rate_hz
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-4 * ratio:
        msg = (f'input rate {input_rate_hz:g} Hz / output rate {output_rate_hz:g} Hz = '
               f'{ratio:.6g} is not an integer >= 1; choose an accelerometer.output_rate_hz '
               f'that divides the input rate (e.g. {input_rate_hz / max(1, math.ceil(ratio)):g}'
               ' Hz)')
        raise ConfigError(msg)
    return int(k)


def validate_stream(t_ns: Any, values: Any, name: str) -> Tuple[np.ndarray, np.ndarray]:
    """Return (int64 stamps, float64 values) as 1-D arrays or raise :class:`StreamError`."""
    t = np.atleast_1d(np.asarray(t_ns))
    x = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if t.ndim != 1 or x.shape != t.shape:
        msg = f'{name}: t_ns shape {t.shape} and value shape {x.shape} must be equal and 1-D'
        raise StreamError(msg)
    if t.size and not np.issubdtype(t.dtype, np.integer):
        msg = f'{name}: t_ns must be integer nanoseconds, got dtype {t.dtype}'
        raise StreamError(msg)
    if not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.isfinite(x))[0])
        msg = f'{name}: value {x[bad]!r} at t_ns={int(t[bad])} is not finite'
        raise StreamError(msg)
    return t.astype(np.int64, copy=False), x


def stream_rngs(seed: int, stream_key: int, n: int) -> Tuple[np.random.Generator, ...]:
    """Return ``n`` independent generators for one sensor from the user's seed."""
    if int(seed) < 0:
        msg = f'seed={seed!r} must be >= 0'
        raise ConfigError(msg)
    children = np.random.SeedSequence([int(seed), stream_key]).spawn(n)
    return tuple(np.random.default_rng(child) for child in children)


class Accelerometer:
    """
    Streaming accelerometer: feed input samples in any chunking, get the sensor's output.

    Parameters
    ----------
    config
        The sensor parameters.
    input_rate_hz
        Sample rate of the input (the simulator's step rate); an integer multiple of
        ``config.output_rate_hz``.
    seed
        Non-negative integer; the same seed gives the same output.

    """

    def __init__(self, config: AccelerometerConfig, input_rate_hz: float, seed: int = 0):
        if not isinstance(config, AccelerometerConfig):
            msg = f'config must be an AccelerometerConfig, got {config!r}'
            raise ConfigError(msg)
        self.config = config
        self.input_rate_hz = float(input_rate_hz)
        self.decimation = decimation_factor(self.input_rate_hz, config.output_rate_hz)
        self.seed = int(seed)
        if config.ideal and self.decimation == 1:
            self.sos = None
        else:
            self.sos = np.ascontiguousarray(signal.butter(
                config.anti_alias_order, config.anti_alias_cutoff_ratio * config.output_rate_hz,
                btype='low', output='sos', fs=self.input_rate_hz), dtype=np.float64)
        self._noise_rng, self._walk_rng, self._drop_rng = stream_rngs(seed, _STREAM_KEY, 3)
        self._zi = None
        self._inputs = 0          # input samples processed so far
        self._outputs = 0         # kept samples (before dropouts) so far
        self._bias_walk_m_s2 = 0.0
        self._drop_until = 0      # kept-sample index up to which a burst drops samples
        self._last_t_ns = None

    @property
    def output_rate_hz(self) -> float:
        """Output data rate in Hz."""
        return self.config.output_rate_hz

    @property
    def group_delay_s(self) -> float:
        """
        Delay of the output behind its stamps at low frequency, s (0 without the filter).

        The anti-alias low-pass's group delay as the frequency goes to zero (flat to ~1e-3
        below a tenth of its cut-off): what a consumer sets as its ``imu_delay_s``.
        """
        if self.sos is None:
            return 0.0
        b, a = signal.sos2tf(self.sos)
        low = 1e-3 * self.config.anti_alias_cutoff_ratio * self.config.output_rate_hz
        return float(signal.group_delay((b, a), w=[low], fs=self.input_rate_hz)[1][0]
                     / self.input_rate_hz)

    def process(self, t_ns: Any, f_m_s2: Any) -> Tuple[np.ndarray, np.ndarray]:
        """
        Process input samples and return the output samples they complete.

        Parameters
        ----------
        t_ns
            Input stamps, integer ns, strictly increasing (also across calls).
        f_m_s2
            Input specific force along z, m/s^2 (+9.81 at rest).

        Returns
        -------
        t_ns_out : numpy.ndarray of int64
            Stamps of the output samples: those of the kept input samples.
        f_out_m_s2 : numpy.ndarray of float64
            The sensor's output; dropped samples are absent.

        """
        t, x = validate_stream(t_ns, f_m_s2, 'Accelerometer.process')
        n = t.size
        if n == 0:
            return np.empty(0, np.int64), np.empty(0, np.float64)
        check_increasing(t, self._last_t_ns, 'Accelerometer.process')
        self._last_t_ns = int(t[-1])
        cfg = self.config
        if self.sos is not None:
            y = self._lowpass(x)
        else:
            y = x.copy()
        index = np.arange(self._inputs, self._inputs + n)
        self._inputs += n
        keep = index % self.decimation == 0
        t_out = t[keep]
        y = y[keep]
        m = t_out.size
        first_out = self._outputs
        self._outputs += m
        if cfg.ideal or m == 0:
            return t_out, y
        noise = self._noise_rng.standard_normal(m) * cfg.noise_std_m_s2
        walk_std_m_s2 = cfg.bias_walk_ug_rts * 1e-6 * G0_M_S2 / math.sqrt(cfg.output_rate_hz)
        steps = self._walk_rng.standard_normal(m) * walk_std_m_s2
        # Sequential sum from the carried value: bit-identical for any chunking.
        walk = np.cumsum(np.concatenate(([self._bias_walk_m_s2], steps)))
        self._bias_walk_m_s2 = float(walk[-1])
        y = (1.0 + cfg.scale_factor_error) * y + cfg.bias_ug * 1e-6 * G0_M_S2 + walk[:-1]
        y = y + noise
        y = self._saturate_quantise(y)
        u = self._drop_rng.random(m)
        drop = self._dropouts(u, first_out)
        return t_out[~drop], y[~drop]

    def _lowpass(self, x: np.ndarray) -> np.ndarray:
        if self._zi is None:
            # steady state of the first sample (a constant 1 g does not ring)
            self._zi = np.ascontiguousarray(signal.sosfilt_zi(self.sos) * x[0])
        if _sosfilt_kernel is None:
            y, self._zi = signal.sosfilt(self.sos, x, zi=self._zi)
            return y
        buf = np.array(x, dtype=np.float64, order='C').reshape(1, -1)
        zi = self._zi.reshape(1, -1, 2)          # a view: the kernel updates the state
        _sosfilt_kernel(self.sos, buf, zi)
        return buf[0]

    def _saturate_quantise(self, y: np.ndarray) -> np.ndarray:
        cfg = self.config
        limit = cfg.range_m_s2
        if cfg.resolution_bits == 0:
            return np.clip(y, -limit, limit)
        step = cfg.quantisation_step_m_s2
        half = 2.0 ** (cfg.resolution_bits - 1)
        codes = np.clip(np.rint(y / step), -half, half - 1.0)
        return codes * step

    def _dropouts(self, u: np.ndarray, first_out: int) -> np.ndarray:
        cfg = self.config
        m = u.size
        drop = np.zeros(m, dtype=bool)
        carried = min(max(self._drop_until - first_out, 0), m)
        drop[:carried] = True
        if cfg.dropout_probability > 0.0:
            pos = carried
            for start in np.flatnonzero(u < cfg.dropout_probability):
                if start < pos:
                    continue
                pos = start + cfg.dropout_burst_samples
                drop[start:pos] = True
                self._drop_until = first_out + pos
        return drop


def check_increasing(t: np.ndarray, last_t_ns: Any, name: str) -> None:
    """Raise :class:`StreamError` unless ``t`` increases strictly and starts after last."""
    if t.size > 1 and np.any(np.diff(t) <= 0):
        bad = int(np.flatnonzero(np.diff(t) <= 0)[0])
        msg = (f'{name}: stamps must increase strictly; t_ns={int(t[bad + 1])} follows '
               f'{int(t[bad])}')
        raise StreamError(msg)
    if last_t_ns is not None and t[0] <= last_t_ns:
        msg = (f'{name}: stamps must increase strictly; t_ns={int(t[0])} follows '
               f'{last_t_ns} from the previous call')
        raise StreamError(msg)
