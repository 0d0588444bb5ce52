"""
Cut one crossing out of the buffered samples: the one implementation of cutting.

Given a :class:`~.tracker.Crossing` and the IMU and odometry samples held around it,
:func:`cut_crossing` returns the :class:`~.record.Passage`:

1. the IMU record is cut from ``entry - margin`` to ``exit + margin`` (margin =
   ``margin_fraction`` x crossing time, clipped to [``min_margin_s``, ``max_margin_s``],
   less where the recording, this approach or the next crossing does not reach so far): the
   margins let the band-pass filter and the Hilbert transform settle outside the bridge
   part;
2. NaN, Inf and absurd samples are dropped (they become gaps); a three-axis record is
   projected on its measured gravity direction (:func:`~.checks.vertical_from_gravity`);
3. the stamps go onto a uniform clock (:func:`~.checks.uniform_clock`);
4. chainage and speed are interpolated at the samples (linear in time) - the estimator maps
   time to chainage with these measured positions, never with x = v t;
5. the mean over the cut record (gravity, sensor bias) is removed, and the samples are
   checked (:func:`~.checks.sample_problem`).
"""
from typing import NamedTuple, Optional

import numpy as np

from .checks import (check_order, MAX_ABS_M_S2, sample_problem, uniform_clock,
                     vertical_from_gravity)
from .record import (Direction, MAX_TILT_DEG, NS, Passage, PassageConfig, PassageWarning,
                     Problem, Status, WarningKind)
from .tracker import Crossing

__all__ = ['cut_crossing', 'Samples']


class Samples(NamedTuple):
    """Buffered samples of both streams (stamps in int64 ns)."""

    imu_t: np.ndarray       # IMU stamps
    imu_f: np.ndarray       # specific force: (N,) vertical, or (N, 3) sensor axes, m/s^2
    odom_t: np.ndarray      # odometry stamps
    odom_x: np.ndarray      # chainage, m
    odom_v: np.ndarray      # speed, m/s


class _Cut(NamedTuple):
    index: int
    crossing: Crossing
    length_m: float
    source: str


def _empty(cut: _Cut, status: Status, problem: Problem, reason: str) -> Passage:
    c = cut.crossing
    t0 = c.entry_ns if c.entry_ns is not None else c.end_ns
    z = np.empty(0)
    return Passage(index=cut.index, t0_ns=int(t0), fs_hz=0.0, accel_m_s2=z, chainage_m=z,
                   speed_m_s=z, entry_index=0, exit_index=0, entry_ns=c.entry_ns,
                   exit_ns=c.exit_ns, bridge_length_m=cut.length_m, status=status,
                   problem=problem, reason=reason, source=cut.source, direction=c.direction)


def _window(c: Crossing, imu_t: np.ndarray, cfg: PassageConfig):
    """Return (w0, w1, hi_ns): the stamps of the record to cut and the end of the crossing."""
    hi_ns = c.exit_ns if c.exit_ns is not None else c.end_ns
    if c.entry_ns is not None:
        margin = cfg.margin_s((hi_ns - c.entry_ns) / NS)
        w0 = c.entry_ns - int(margin * NS)
    else:
        margin = cfg.max_margin_s
        w0 = int(imu_t[0]) if imu_t.size else hi_ns
    w1 = hi_ns + int(margin * NS) if c.exit_ns is not None else hi_ns
    if c.start_limit_ns is not None:     # not before this approach began
        w0 = max(w0, c.start_limit_ns)
    if c.end_limit_ns is not None:       # not into the next approach
        w1 = min(w1, max(c.end_limit_ns, hi_ns))
    return w0, w1, hi_ns


def _finite(f: np.ndarray) -> np.ndarray:
    """Mask of the samples that are measurements (False for NaN/Inf and absurd values)."""
    ok = np.abs(f) < MAX_ABS_M_S2
    return ok if ok.ndim == 1 else np.all(ok, axis=1)


def _bounds(c: Crossing, t0: int, fs: float, n: int):
    """Return (entry_index, exit_index) of the crossing on the uniform clock."""
    entry = int(np.ceil((c.entry_ns - t0) / NS * fs - 1e-6)) if c.entry_ns is not None else 0
    entry = min(max(entry, 0), n)
    if c.exit_ns is not None:
        exit_ = int(np.floor((c.exit_ns - t0) / NS * fs + 1e-6)) + 1
    else:
        exit_ = n
    return entry, min(max(exit_, entry), n)


def _clock_warnings(clock, on_gaps, non_finite: int) -> list:
    out = []
    if on_gaps:
        longest = max(g.duration_s for g in on_gaps)
        out.append(PassageWarning(
            WarningKind.GAPS, f'{len(on_gaps)} gap(s) in the IMU stamps on the bridge (longest '
            f'{longest:.4f} s), filled by interpolation'))
    if clock.duplicates:
        out.append(PassageWarning(
            WarningKind.DUPLICATES,
            f'{clock.duplicates} IMU sample(s) with a repeated stamp dropped'))
    if clock.resampled:
        out.append(PassageWarning(
            WarningKind.RESAMPLED, f'IMU stamps deviate from a uniform clock by up to '
            f'{clock.jitter:.3g} periods: resampled to {clock.fs_hz:.6g} Hz'))
    if non_finite:
        out.append(PassageWarning(
            WarningKind.NON_FINITE, f'{non_finite} non-finite (NaN/Inf) or absurd (|value| >= '
            f'{MAX_ABS_M_S2:.0e} m/s^2) IMU sample(s) dropped'))
    return out


def _speed_warning(v_on: np.ndarray) -> Optional[PassageWarning]:
    if not (v_on.size and np.all(np.isfinite(v_on))):
        return None
    mean_v = float(np.mean(v_on))
    if mean_v > 0 and np.std(v_on) > 0.1 * mean_v:
        return PassageWarning(
            WarningKind.SPEED, f'speed varies on the bridge by {np.std(v_on) / mean_v:.0%} of '
            f'its mean {mean_v:.3f} m/s: the envelope scales with speed')
    return None


def _tilt_warning(tilt_deg: Optional[float], axis) -> Optional[PassageWarning]:
    if tilt_deg is None or tilt_deg <= MAX_TILT_DEG:
        return None
    return PassageWarning(
        WarningKind.TILT, f'the IMU z axis is tilted {tilt_deg:.1f} deg from the measured '
        f'gravity direction ({", ".join(f"{a:.3f}" for a in axis)} in the sensor frame, more '
        f'than {MAX_TILT_DEG:g} deg): the vertical was taken from gravity')


def cut_crossing(crossing: Crossing, samples: Samples, *, index: int, length_m: float,
                 config: PassageConfig, source: str = '') -> Passage:
    """
    Cut one crossing from the buffered samples.

    Parameters
    ----------
    crossing : Crossing
        From the tracker.
    samples : Samples
        Buffered IMU and odometry samples (stamps in time order).
    index : int
        Running number of the passage.
    length_m : float
        Bridge length, m.
    config : PassageConfig
        Cutter options.
    source : str
        Recorded in the passage.

    Returns
    -------
    Passage
        Complete, partial or rejected (with its reason).

    Raises
    ------
    TimeOrderError
        If the IMU stamps in the window go backwards.

    """
    cut = _Cut(index, crossing, float(length_m), source)
    c, cfg = crossing, config
    if c.problem.motion:
        return _empty(cut, Status.REJECTED, c.problem, c.reason)
    status = Status.PARTIAL if c.problem in (Problem.PARTIAL_ENTRY, Problem.PARTIAL_EXIT) \
        else Status.COMPLETE
    imu_t = samples.imu_t
    w0, w1, hi_ns = _window(c, imu_t, cfg)
    i0 = int(np.searchsorted(imu_t, w0, side='left'))
    i1 = int(np.searchsorted(imu_t, w1, side='right'))
    t, f = imu_t[i0:i1], samples.imu_f[i0:i1]
    if t.size < 2:
        reason = (f'only {t.size} IMU sample(s) between {w0} ns and {w1} ns '
                  f'(no IMU data over the crossing)')
        if imu_t.size and (imu_t[-1] < w0 or imu_t[0] > w1):
            reason += (f'; the IMU stamps span {int(imu_t[0])}..{int(imu_t[-1])} ns, outside '
                       f'the crossing: are IMU and odometry stamped by different clocks '
                       f'(e.g. wall time and sim time)?')
        return _empty(cut, Status.REJECTED, Problem.INSUFFICIENT, reason)
    check_order(t, 'imu_t_ns')
    finite = _finite(f)
    non_finite = int(finite.size - np.count_nonzero(finite))
    if non_finite:          # NaN/Inf samples are dropped: they become gaps
        t, f = t[finite], f[finite]
        if t.size < 2:
            reason = (f'all but {t.size} of the IMU samples over the crossing are NaN, Inf '
                      f'or absurd (|value| >= {MAX_ABS_M_S2:.0e} m/s^2)')
            return _empty(cut, Status.REJECTED, Problem.INSUFFICIENT, reason)
    tilt = axis = None
    if f.ndim == 2:
        f, axis, tilt = vertical_from_gravity(f)
    return _passage(cut, status, samples, t, f, non_finite=non_finite, hi_ns=hi_ns,
                    cfg=cfg, tilt=(tilt, axis))


def _passage(cut: _Cut, status: Status, samples: Samples, t, f, *, non_finite: int,
             hi_ns: int, cfg: PassageConfig, tilt) -> Passage:
    """Put the finite vertical samples of a crossing on a clock and check them."""
    c = cut.crossing
    clock = uniform_clock(t, f, cfg)
    n, fs = clock.values.size, clock.fs_hz
    rel_s = np.arange(n) / fs
    if samples.odom_t.size:
        o_rel = (samples.odom_t - clock.t0_ns) / NS
        chain = np.interp(rel_s, o_rel, samples.odom_x)
        speed = np.interp(rel_s, o_rel, samples.odom_v)
        if c.direction == Direction.REVERSE:
            speed = np.abs(speed)
    else:
        chain = np.full(n, np.nan)
        speed = np.full(n, np.nan)
    entry_index, exit_index = _bounds(c, clock.t0_ns, fs, n)
    on_gaps = [g for g in clock.gaps if c.entry_ns is None or c.entry_ns
               <= g.start_stamp_ns <= hi_ns]
    warnings = _clock_warnings(clock, on_gaps, non_finite)
    samples_on = exit_index - entry_index
    on_lo = c.entry_ns if c.entry_ns is not None else int(t[0])
    on = (t >= on_lo) & (t <= hi_ns)
    bad, units = sample_problem(f[on], f, on_gaps, samples_on, fs, cfg)
    if units:
        warnings.append(PassageWarning(WarningKind.UNITS, units))
    problem, reason = c.problem, c.reason
    if status == Status.COMPLETE and samples_on < cfg.min_samples:
        status, problem = Status.REJECTED, Problem.INSUFFICIENT
        reason = (f'{samples_on} IMU samples on the bridge, fewer than '
                  f'min_samples={cfg.min_samples}')
    unusable = f'{bad[0]}: {bad[1]}' if status == Status.COMPLETE and bad else ''
    extra = (_speed_warning(speed[entry_index:exit_index]), _tilt_warning(*tilt))
    warnings += [w for w in extra if w is not None]
    return Passage(index=cut.index, t0_ns=clock.t0_ns, fs_hz=float(fs),
                   accel_m_s2=clock.values - np.mean(clock.values), chainage_m=chain,
                   speed_m_s=speed, entry_index=entry_index, exit_index=exit_index,
                   entry_ns=c.entry_ns, exit_ns=c.exit_ns, bridge_length_m=cut.length_m,
                   gaps=clock.gaps, duplicates=clock.duplicates, resampled=clock.resampled,
                   status=status, problem=problem, reason=reason, warnings=tuple(warnings),
                   source=cut.source, unusable=unusable, direction=c.direction,
                   tilt_deg=None if tilt[0] is None else float(tilt[0]))
