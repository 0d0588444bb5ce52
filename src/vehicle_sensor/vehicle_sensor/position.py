"""
Position sensor of the instrumented vehicle: chainage along the deck and speed.

Input: the true chainage (m, from the entry support) and speed (m/s) at the simulator's
stamps. Output, at about ``rate_hz``:

- *Sample instants*: the first input sample, then the first input sample at or after each
  instant of the grid t0 + n / rate_hz (t0 = first input stamp). Output samples are stamped
  with the instant of that input sample (the reporting instant). If the input rate is not a
  multiple of ``rate_hz`` the intervals jitter by one input step, as a real receiver's would.
- *Latency*: the reported position is the true position ``latency_s`` seconds *earlier*
  (linear interpolation between input samples), stamped at the reporting instant; a
  consumer that trusts the stamp places the vehicle ``speed * latency_s`` behind where it
  is. Reports start once ``latency_s`` has elapsed since the first input (before that the
  delayed value does not exist yet).
- *Noise*: independent Gaussian errors on chainage (``noise_m``) and speed
  (``speed_noise_m_s``), one draw of each per output sample, from generators of their own.

``ideal: true`` turns noise and latency off (the rate stays). The output does not depend on
how the input is split into calls of :meth:`PositionSensor.process`.
"""
from dataclasses import dataclass
from typing import Any, Tuple

import numpy as np

from vehicle_sensor.accelerometer import validate_stream, check_increasing, stream_rngs
from vehicle_sensor.errors import ConfigError
from driveby_common.config import check_fields, DictConfig, param

_STREAM_KEY = 0x905
"""Mixed into the seed so the position streams differ from the accelerometer's."""


@dataclass(frozen=True)
class PositionConfig(DictConfig):
    """Position sensor parameters (e.g. wheel odometry fused with GNSS); validated."""

    error_cls = ConfigError

    ideal: bool = param(False, 'Turn noise and latency off (the rate stays)')
    rate_hz: float = param(50.0, 'Output rate in Hz', lo=0.01, hi=1.0e6)
    noise_m: float = param(0.01, 'Standard deviation of the chainage error in m',
                           lo=0.0, hi=1.0e3)
    speed_noise_m_s: float = param(0.01, 'Standard deviation of the speed error in m/s',
                                   lo=0.0, hi=1.0e3)
    latency_s: float = param(
        0.0, 'Latency in s: the reported position is the true one this long before the '
        'reporting instant (its stamp)', lo=0.0, hi=60.0)

    def __post_init__(self):
        check_fields(self, ConfigError)


class PositionSensor:
    """
    Streaming position sensor; see the module docstring for the model.

    Parameters
    ----------
    config
        The sensor parameters.
    seed
        Non-negative integer; the same seed gives the same output.

    """

    def __init__(self, config: PositionConfig, seed: int = 0):
        if not isinstance(config, PositionConfig):
            msg = f'config must be a PositionConfig, got {config!r}'
            raise ConfigError(msg)
        self.config = config
        self.seed = int(seed)
        self._pos_rng, self._speed_rng = stream_rngs(seed, _STREAM_KEY, 2)
        self._latency_ns = 0 if config.ideal else int(round(config.latency_s * 1e9))
        self._t0_ns = None
        self._last_slot = -1
        self._last_t_ns = None
        # Recent input kept for interpolating the delayed truth.
        self._hist_t = np.empty(0, np.int64)
        self._hist_x = np.empty(0, np.float64)
        self._hist_v = np.empty(0, np.float64)

    def process(self, t_ns: Any, chainage_m: Any,
                speed_m_s: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Process true samples and return the sensor's reports they complete.

        Parameters
        ----------
        t_ns
            Input stamps, integer ns, strictly increasing (also across calls).
        chainage_m, speed_m_s
            True chainage and speed at those stamps.

        Returns
        -------
        t_ns_out, chainage_out_m, speed_out_m_s : numpy.ndarray
            Reporting instants (int64 ns) and the reported values.

        """
        t, x = validate_stream(t_ns, chainage_m, 'PositionSensor.process')
        v = validate_stream(t_ns, speed_m_s, 'PositionSensor.process')[1]
        if t.size == 0:
            return np.empty(0, np.int64), np.empty(0), np.empty(0)
        check_increasing(t, self._last_t_ns, 'PositionSensor.process')
        self._last_t_ns = int(t[-1])
        if self._t0_ns is None:
            self._t0_ns = int(t[0])
        cfg = self.config
        # Grid slot of every sample; a sample that enters a new slot is reported.
        elapsed_s = (t - self._t0_ns).astype(np.float64) * 1e-9
        slots = np.floor(elapsed_s * cfg.rate_hz + 1e-6).astype(np.int64)
        previous = np.concatenate(([self._last_slot], slots[:-1]))
        report = slots > previous
        self._last_slot = int(slots[-1])
        # Truth at (reporting instant - latency).
        hist_t = np.concatenate((self._hist_t, t))
        hist_x = np.concatenate((self._hist_x, x))
        hist_v = np.concatenate((self._hist_v, v))
        t_rep = t[report]
        if self._latency_ns == 0:
            x_rep, v_rep = x[report], v[report]
        else:
            query = t_rep - self._latency_ns
            valid = query >= self._t0_ns
            t_rep, query = t_rep[valid], query[valid]
            rel_q = (query - self._t0_ns).astype(np.float64)
            rel_h = (hist_t - self._t0_ns).astype(np.float64)
            x_rep = np.interp(rel_q, rel_h, hist_x)
            v_rep = np.interp(rel_q, rel_h, hist_v)
        keep_from = max(int(np.searchsorted(hist_t, int(t[-1]) - self._latency_ns,
                                            side='right')) - 1, 0)
        self._hist_t = hist_t[keep_from:]
        self._hist_x = hist_x[keep_from:]
        self._hist_v = hist_v[keep_from:]
        m = t_rep.size
        if cfg.ideal or m == 0:
            return t_rep, np.array(x_rep, np.float64), np.array(v_rep, np.float64)
        x_out = x_rep + self._pos_rng.standard_normal(m) * cfg.noise_m
        v_out = v_rep + self._speed_rng.standard_normal(m) * cfg.speed_noise_m_s
        return t_rep, x_out, v_out
