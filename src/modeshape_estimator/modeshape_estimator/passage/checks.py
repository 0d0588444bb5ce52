"""
Checks of the raw samples of a crossing, and the vertical of a three-axis IMU.

* stamps: converted to int64 ns, checked for order (a stamp older than its predecessor is
  a :class:`~modeshape_estimator.errors.TimeOrderError`);
* clock: repeated stamps dropped, gaps found, jittered stamps resampled onto a uniform clock
  (cubic spline; linear across gaps); uniform stamps are copied unchanged;
* samples: a constant, saturated or too gappy record is unusable; a mean near 1 suggests g;
* vertical: a three-axis IMU may be mounted any way up (field installations often have y
  up), so the vertical is the measured gravity direction - the mean specific-force vector
  over the record - not the sensor's z axis; the tilt between the two is reported.
"""
import math
from typing import NamedTuple, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline

from ..errors import PassageError, TimeOrderError
from .record import Gap, NS, PassageConfig

__all__ = ['as_stamps', 'check_order', 'Clock', 'MAX_ABS_M_S2', 'sample_problem', 'SATURATION_RUN',
           'saturated_run', 'uniform_clock', 'Vertical', 'vertical_from_gravity']

#: Consecutive samples flat at the record's extreme that count as a saturated sensor.
SATURATION_RUN = 8
#: Larger IMU values (about 1e8 g) are no measurement: dropped like NaN (they would overflow).
MAX_ABS_M_S2 = 1e9


def as_stamps(t_ns: ArrayLike, name: str) -> np.ndarray:
    """
    Return stamps as int64 ns.

    Parameters
    ----------
    t_ns : array_like
        Stamps, ns (integers, or floats rounded to the nearest ns).
    name : str
        Name of the stream for the error message.

    Returns
    -------
    ndarray of int64
        The stamps (at least 1-D).

    Raises
    ------
    TimeOrderError
        If a float stamp is not finite.

    """
    t = np.atleast_1d(np.asarray(t_ns))
    if t.dtype.kind not in 'iu':
        if t.size and not np.all(np.isfinite(t)):
            msg = f'{name} holds non-finite stamps'
            raise TimeOrderError(msg)
        t = np.round(t.astype(np.float64))
    return t.astype(np.int64)


def check_order(t: np.ndarray, name: str, last: Optional[int] = None) -> None:
    """
    Raise if stamps go backwards.

    Parameters
    ----------
    t : ndarray of int64
        Stamps, ns.
    name : str
        Name of the stream for the message.
    last : int, optional
        The stream's previous stamp, ns.

    Raises
    ------
    TimeOrderError
        Naming the first stamp older than its predecessor.

    """
    if t.size == 0:
        return
    if last is not None and t[0] < last:
        msg = (f'{name}: stamp {int(t[0])} ns is older than the previous one {int(last)} ns '
               f'(time must not go backwards)')
        raise TimeOrderError(msg)
    d = np.diff(t)
    bad = np.flatnonzero(d < 0)
    if bad.size:
        i = int(bad[0]) + 1
        msg = (f'{name}: stamp[{i}]={int(t[i])} ns is older than stamp[{i - 1}]='
               f'{int(t[i - 1])} ns (time must not go backwards)')
        raise TimeOrderError(msg)


class Clock(NamedTuple):
    """Samples on a uniform clock (:func:`uniform_clock`)."""

    t0_ns: int          # stamp of sample 0
    fs_hz: float        # sample rate (0 for fewer than 2 samples)
    values: np.ndarray  # samples on the clock
    gaps: tuple         # Gap records
    duplicates: int     # samples dropped for a repeated stamp
    resampled: bool     # True when the values were interpolated onto the clock
    jitter: float       # largest deviation of a stamp from the clock, periods


def uniform_clock(t_ns: np.ndarray, f: np.ndarray, cfg: PassageConfig) -> Clock:
    """
    Drop duplicates, find gaps, resample onto a uniform clock.

    Parameters
    ----------
    t_ns : ndarray of int64
        Non-decreasing stamps, ns.
    f : ndarray
        Samples at the stamps.
    cfg : PassageConfig
        ``gap_factor`` and ``jitter_tolerance``.

    Returns
    -------
    Clock
        The samples on a uniform clock with what was found on the way.

    """
    keep = np.ones(t_ns.size, bool)
    keep[1:] = np.diff(t_ns) > 0
    duplicates = int(t_ns.size - np.count_nonzero(keep))
    t_ns = t_ns[keep]
    f = f[keep]
    t0 = int(t_ns[0])
    if t_ns.size < 2:
        return Clock(t0, 0.0, f.astype(np.float64), (), duplicates, False, 0.0)
    rel_ns = (t_ns - t0).astype(np.float64)
    d = np.diff(rel_ns)
    dt0 = float(np.median(d))
    # nominal clock: least-squares line through (sample number, stamp), robust to jitter
    # sample numbers from the intervals (each one period, or several across a gap), so a
    # jitter below half a period never miscounts; then a least-squares line through them
    k = np.concatenate([[0.0], np.cumsum(np.maximum(np.round(d / dt0), 1.0))])
    km = k.mean()
    dk = k - km
    dt = float(np.sum(dk * (rel_ns - rel_ns.mean())) / max(np.sum(dk ** 2), 1e-300))
    b = float(rel_ns.mean() - dt * km)
    n_int = int(k[-1])
    gap_idx = np.flatnonzero(d > cfg.gap_factor * dt)
    gaps = tuple(Gap(int(t_ns[i]), float(d[i] / NS)) for i in gap_idx)
    jitter = float(np.max(np.abs(rel_ns - (b + k * dt))) / dt)
    if not gaps and t_ns.size == n_int + 1 and jitter <= cfg.jitter_tolerance:
        return Clock(t0, NS / dt, f.astype(np.float64), gaps, duplicates, False, jitter)
    # uniform grid inside the recorded span
    k_first = int(np.ceil(-b / dt - 1e-9))
    k_last = int(np.floor((rel_ns[-1] - b) / dt + 1e-9))
    grid = b + np.arange(k_first, k_last + 1) * dt
    t0_grid = t0 + int(round(grid[0]))
    grid = grid - (t0_grid - t0)
    rel_ns = rel_ns - (t0_grid - t0)
    t0 = t0_grid
    rel_s = rel_ns / NS
    grid_s = grid / NS
    if t_ns.size >= 4:
        values = CubicSpline(rel_s, f, bc_type='not-a-knot')(grid_s)
    else:
        values = np.interp(grid_s, rel_s, f)
    for i in gap_idx:     # no spline overshoot across gaps: linear there
        inside = (grid > rel_ns[i]) & (grid < rel_ns[i + 1])
        values[inside] = np.interp(grid[inside], rel_ns[i:i + 2], f[i:i + 2])
    return Clock(t0, NS / dt, values, gaps, duplicates, True, jitter)


def _longest_run(mask):
    """Return (length, start) of the longest run of True in ``mask``."""
    if not mask.any():
        return 0, 0
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    k = int(np.argmax(ends - starts))
    return int(ends[k] - starts[k]), int(starts[k])


def sample_problem(f_on: np.ndarray, f_all: np.ndarray, on_gaps, samples: int, fs: float,
                   cfg: PassageConfig) -> Tuple[object, str]:
    """
    Check the raw samples of a crossing; return ((problem, reason) or None, units warning).

    ``f_on`` are the (finite) raw samples between entry and exit, ``f_all`` those of the cut
    record. A constant signal, a run of >= ``SATURATION_RUN`` samples flat at the extreme
    value entered with steps larger than the quantisation (a clipped sensor), a gap longer
    than ``max_gap_s`` or more than ``max_lost_fraction`` of the samples lost make the
    passage unusable. A mean near 1 (not 9.81) suggests the data are in g.
    """
    units = ''
    mean = float(np.mean(f_all)) if f_all.size else 0.0
    if 0.5 <= abs(mean) <= 2.0:
        units = (f'mean specific force {mean:.4g} on the record: the acceleration looks like '
                 f'it is in g, not m/s^2 (expected ~9.81 at rest, z up); frequencies and '
                 f'normalised shapes hold, envelopes are 9.81 times too small')
    if on_gaps:
        longest = max(g.duration_s for g in on_gaps)
        lost = sum(max(round(g.duration_s * fs) - 1, 0) for g in on_gaps)
        if longest > cfg.max_gap_s:
            return ('gaps', f'gap of {longest:.3f} s in the IMU stamps on the bridge, longer '
                    f'than max_gap_s={cfg.max_gap_s} s'), units
        if samples > 0 and lost > cfg.max_lost_fraction * samples:
            return ('gaps', f'{lost} IMU samples lost on the bridge ({lost / samples:.1%}), '
                    f'more than max_lost_fraction={cfg.max_lost_fraction}'), units
    if f_on.size < 2:
        return None, units
    hi, lo = float(np.max(f_on)), float(np.min(f_on))
    if hi == lo:
        return ('constant', f'the IMU signal is constant ({hi:.6g} m/s^2) on the bridge: '
                'sensor stuck or not connected'), units
    clip = saturated_run(f_on)
    if clip is not None:
        run, level = clip
        return ('saturated', f'{run} consecutive IMU samples flat at {level:.6g} m/s^2 '
                f'on the bridge: the sensor saturated (range limit); the bridge '
                f'response is clipped'), units
    return None, units


def saturated_run(values: np.ndarray) -> Optional[Tuple[int, float]]:
    """
    Return ``(run, level)`` of a clipped record, or None.

    A run of >= ``SATURATION_RUN`` samples flat at the record's extreme value, entered or
    left with a step larger than twice the quantisation (the smallest change of the record):
    a smooth peak that rests a few quantisation steps at its top is no clip.
    """
    f = np.asarray(values, dtype=np.float64)
    steps = np.abs(np.diff(f))
    if not np.any(steps > 0):
        return None
    q = float(np.min(steps[steps > 0]))       # quantisation step (or smallest change)
    for level in (float(np.max(f)), float(np.min(f))):
        run, start = _longest_run(f == level)
        if run < SATURATION_RUN:
            continue
        before = f[max(start - 3, 0):start + 1]
        after = f[start + run - 1:start + run + 3]
        approach = max(float(np.max(np.abs(np.diff(before)), initial=0.0)),
                       float(np.max(np.abs(np.diff(after)), initial=0.0)))
        if approach > 2.0 * q:
            return run, level
    return None


class Vertical(NamedTuple):
    """The vertical specific force of a three-axis record (:func:`vertical_from_gravity`)."""

    values: np.ndarray      # specific force along the measured gravity direction, m/s^2
    axis: np.ndarray        # unit vector of that direction in the sensor frame
    tilt_deg: float         # angle between it and the sensor's z axis, deg


def vertical_from_gravity(f_xyz: np.ndarray) -> Vertical:
    """
    Project a three-axis specific force on the measured gravity direction.

    At rest and on average over a drive, an accelerometer measures the reaction to gravity,
    pointing up: the unit mean specific-force vector is the sensor's vertical, whichever
    way it is mounted. Projected on it, the record is what a z-up sensor would have given
    (vehicle accelerations along the deck average out over the record).

    Parameters
    ----------
    f_xyz : ndarray, shape (N, 3)
        Specific force along the sensor's x, y, z axes, m/s^2 (finite).

    Returns
    -------
    Vertical
        Projected values (N,), the unit gravity direction and its tilt from z (deg).

    Raises
    ------
    PassageError
        If the array is not (N, 3) with N >= 1, or the mean specific force is zero (no
        gravity measured: free fall or a dead sensor).

    """
    f = np.asarray(f_xyz, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 1:
        msg = f'three-axis specific force must have shape (N, 3), N >= 1; got {f.shape}'
        raise PassageError(msg)
    mean = np.mean(f, axis=0)
    norm = float(np.linalg.norm(mean))
    if not (math.isfinite(norm) and norm > 0.0):
        msg = (f'mean specific force {mean.tolist()} m/s^2 has no direction: no gravity '
               f'measured (free fall or a dead sensor)')
        raise PassageError(msg)
    axis = mean / norm
    tilt = math.degrees(math.acos(min(max(float(axis[2]), -1.0), 1.0)))
    return Vertical(f @ axis, axis, tilt)
