"""
Timing of the accelerometers against the odometry, checked by the model-based fit itself.

Why
---
The model of :mod:`.model_fit` drives each mode with the wheel forces: the static wheel
loads at the odometry's chainages, on the odometry's clock, plus the dynamic forces and the
deck's response measured by the accelerometers, on theirs. A delay ``tau`` of the
accelerometer data behind its stamps (an anti-alias filter's group delay: 2.6 ms for the
sensor presets at 1 kHz, :attr:`vehicle_sensor.accelerometer.Accelerometer.group_delay_s`)
shifts the phase between the two by ``w tau``, so the highest mode suffers first (the
12 t truck at 2 m/s, mode 3: paper MAC 0.997 at 1 ms, 0.85 at 3 ms), while its residual
stays within the fixed limits of the trust. The passage cutter takes a known delay off the
stamps (``imu_delay_s``); this module finds one that was not.

How
---
The top mode's band residual is sharply least at the right timing (each sample off adds
about a fifth of it on the smooth-road drives). The accelerometer streams are shifted
against the chainage by one sample each way and the fit repeated (the same loaded
frequencies); while a shift lowers the residual the walk goes on, up to ``MAX_SHIFT_S``;
the offset is the vertex of the parabola through the lowest residual and its neighbours, in
samples (positive: the data lag their stamps). More than half a sample (the record's own
resolution) means the stamps are off: :func:`timing_offset` says by how much, and
:func:`corrected_estimate` refits with the streams shifted by it (fractional, interpolated)
when the walk brackets the least, so that the result is the fit at the timing the data
prefer and the user is told the ``imu_delay_s`` to set. Where the model leaves most of the
top band unexplained (a residual of ``INFORMATIVE_RESIDUAL`` or more: less than half of its
energy explained) the residual's least does not mark the timing: on a road-cancelled fit,
whose band the road's residue fills, the top mode's lobe SNR marks it instead (``score``,
highest at the right timing), otherwise the check is not made
(:func:`~.from_record.record_timing`). No rclpy here.
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple, Optional, Sequence

import numpy as np

__all__ = ['corrected_estimate', 'INFORMATIVE_RESIDUAL', 'MAX_SHIFT_S', 'TimingCheck', 'shifted',
           'timing_offset']

#: Longest walk of the timing check, s
MAX_SHIFT_S = 0.02
#: Top mode's residual below which the check is made: the fit explains half of the band's
#: energy or more
INFORMATIVE_RESIDUAL = 0.5 ** 0.5


class TimingCheck(NamedTuple):
    """What :func:`timing_offset` returns."""

    offset_samples: float       # vertex of the top mode's residual, samples (+: data late)
    offset_s: float             # the same in seconds
    residuals: tuple            # (shift in samples, score: top mode's residual) tried
    consistent: bool            # |offset| <= half a sample
    bracketed: bool = True      # the least lies inside the walk (not at MAX_SHIFT_S)
    corrected: bool = False     # the estimate was refitted at the offset


def shifted(streams: Any, samples: float) -> Any:
    """
    Return ``streams`` with every accelerometer read ``samples`` later (ends held).

    ``out[n] = a[n + samples]``: data that lag their stamps by ``samples`` are realigned; a
    fractional shift ``s`` interpolates linearly (a sine errs by at most
    ``s (1 - s) (w dt)^2 / 2`` of its amplitude: below 2e-3 under 0.02 fs, where the bridge
    modes lie).
    """
    def move(a):
        if a is None or samples == 0:
            return a
        if float(samples) != int(samples):
            n = np.arange(a.shape[0], dtype=np.float64)
            return np.stack([np.interp(n + float(samples), n, col) for col in a.T], axis=1)
        k = int(samples)
        out = np.empty_like(a)
        if k > 0:
            out[:-k], out[-k:] = a[k:], a[-1]
        else:
            out[-k:], out[:-k] = a[:k], a[0]
        return out
    return streams._replace(body_accel_m_s2=move(streams.body_accel_m_s2),
                            axle_accel_m_s2=move(streams.axle_accel_m_s2))


def timing_offset(streams: Any, vehicle: Any, loaded_hz: Sequence[float],
                  positions_m: Any, *, residual: Optional[float] = None,
                  score: Optional[Callable[[Any, Any], float]] = None,
                  **fit_options: Any) -> TimingCheck:
    """
    Return the timing of the accelerometers against the chainage that the fit prefers.

    Parameters
    ----------
    streams : WheelStreams
        The accelerometers and the wheels' chainages.
    vehicle : TwoAxleParams, mapping or TwoAxleVehicle-like
        The vehicle model.
    loaded_hz : sequence of float
        The loaded frequencies of the fit (every refit starts there).
    positions_m : array_like
        Chainages of the shape samples, m.
    residual : float, optional
        The top mode's residual at the stamps given (refitted when None).
    score : callable, optional
        ``score(estimate, streams)``, lower at the better timing, in place of the top
        mode's residual (e.g. minus its lobe SNR, :func:`~.fit_trust.top_snr_db`).
    **fit_options
        ``search``, ``gravity_m_s2``, ``cancel_road`` of
        :func:`~.two_axle.estimate_two_axle` (as the fit was made).

    Returns
    -------
    TimingCheck

    """
    from .two_axle import estimate_two_axle

    def top(shift):
        moved = shifted(streams, shift)
        est = estimate_two_axle(moved, vehicle, frequencies_hz=loaded_hz,
                                positions_m=positions_m, method='model', identify=None,
                                **fit_options)
        return float(est.fits[-1].residual) if score is None else float(score(est, moved))

    tried = {0: float(residual) if residual is not None and score is None else top(0)}
    for step in (1, -1):
        tried[step] = top(step)
    best = min(tried, key=tried.get)
    limit = max(1, int(MAX_SHIFT_S * float(streams.fs_hz)))
    while best != 0 and abs(best) < limit:
        nxt = best + int(np.sign(best))
        tried[nxt] = top(nxt)
        if tried[nxt] >= tried[best]:
            break
        best = nxt
    lo, mid, hi = (tried.get(best + d) for d in (-1, 0, 1))
    vertex = float(best)
    if lo is not None and hi is not None and lo + hi - 2.0 * mid > 0:
        vertex += 0.5 * (lo - hi) / (lo + hi - 2.0 * mid)
    return TimingCheck(vertex, vertex / float(streams.fs_hz),
                       tuple(sorted(tried.items())), abs(vertex) <= 0.5, abs(best) < limit)


def corrected_estimate(est: Any, streams: Any, vehicle: Any, timing: Optional[TimingCheck],
                       positions_m: Any, **fit_options: Any) -> tuple:
    """
    Return the estimate, its streams and its timing, refitted at an offset that was found.

    Parameters
    ----------
    est : TwoAxleEstimate
        The model-based estimate at the stamps given.
    streams : WheelStreams
        Its accelerometers.
    vehicle : TwoAxleParams, mapping or TwoAxleVehicle-like
        The vehicle model.
    timing : TimingCheck or None
        :func:`timing_offset` of ``est`` (None: not checked).
    positions_m : array_like
        Chainages of the shape samples, m.
    **fit_options
        As :func:`timing_offset`.

    Returns
    -------
    (TwoAxleEstimate, WheelStreams, TimingCheck or None)
        Unchanged unless the offset is more than half a sample and bracketed by the walk:
        then the fit at the same loaded frequencies with the streams :func:`shifted` by
        the offset (fractional), its identification and road notes kept, and the timing
        marked ``corrected``.

    """
    from .two_axle import estimate_two_axle
    if timing is None or timing.consistent or not timing.bracketed:
        return est, streams, timing
    moved = shifted(streams, timing.offset_samples)
    again = estimate_two_axle(moved, vehicle, frequencies_hz=est.frequencies_hz,
                              positions_m=positions_m, method='model', identify=None,
                              **fit_options)
    again = again._replace(given_frequencies_hz=est.given_frequencies_hz,
                           frequency_shift=est.frequency_shift, transients=est.transients,
                           identification=est.identification)
    return again, moved, timing._replace(corrected=True)
