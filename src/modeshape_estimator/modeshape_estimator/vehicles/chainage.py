"""
The odometry's chainage as a smooth function of time, for the model-based fit.

The fit of :mod:`.model_fit` drives each mode with the wheel forces times ``phi(x(t))`` and
takes the response at ``phi(x(t))``: the chainage enters every mode's band. A vehicle's
chainage is a smooth function of time (its speed changes through the drive and the brakes,
over seconds), but a position sensor reports it with independent errors per sample
(``noise_m``, e.g. 1 cm at 50 Hz), and the passage interpolates those reports linearly onto
the IMU clock. That noise is broadband: the static wheel loads times ``phi'(x) * error``
put it into every band, where the true forcing (``phi(x(t))`` sweeps at ``n v / (2 L)``,
well below the bridge's frequencies) puts almost nothing, and the fit of the higher modes
drowns in it (the truck at 8 m/s with the default 1 cm position noise: mode 2's lobe SNR
-10 dB, MAC 0.22).

:func:`smooth_chainage` recovers the reports from the interpolated chainage (the samples
at its kinks, where the slope changes) and fits them with a cubic smoothing spline whose
smoothing is chosen by generalised cross-validation (:func:`scipy.interpolate.
make_smoothing_spline`, ``lam=None``): the smoothest curve the reports support, with no
constant of ours; noise-free reports of a steady or varying speed are kept to rounding
(cross-validation then picks no smoothing that changes them).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import make_smoothing_spline

__all__ = ['report_indices', 'smooth_chainage']

MIN_REPORTS = 8
"""Fewer kinks than this: the chainage is a straight line already (or too short to fit)."""

KINK_RELATIVE = 1.0e-7
"""A slope change counts as a kink above this fraction of the largest step per sample
(the rounding of a straight line at double precision stays ~1e-13 of its steps)."""


def report_indices(chainage_m: ArrayLike) -> np.ndarray:
    """
    Return the samples of a linearly interpolated chainage nearest to its reports (kinks).

    Parameters
    ----------
    chainage_m : array_like (N,)
        Chainage on a uniform clock, linear between the position sensor's reports.

    Returns
    -------
    numpy.ndarray of int
        One index per kink (the largest slope change of each run of adjacent ones),
        ascending.

    """
    x = np.asarray(chainage_m, dtype=np.float64)
    if x.size < 3:
        return np.empty(0, np.int64)
    step = float(np.max(np.abs(np.diff(x))))
    bend = np.abs(np.diff(x, 2))
    kinks = np.flatnonzero(bend > KINK_RELATIVE * max(step, 1e-300)) + 1
    if kinks.size == 0:
        return kinks.astype(np.int64)
    runs = np.split(kinks, np.flatnonzero(np.diff(kinks) > 1) + 1)
    return np.array([r[np.argmax(bend[r - 1])] for r in runs], dtype=np.int64)


def smooth_chainage(chainage_m: ArrayLike, fs_hz: float) -> np.ndarray:
    """
    Return the chainage on the same clock as a smoothing spline of its reports.

    Parameters
    ----------
    chainage_m : array_like (N,)
        Chainage interpolated linearly between the position reports onto a uniform clock.
    fs_hz : float
        The clock's rate, Hz.

    Returns
    -------
    numpy.ndarray (N,)
        The cross-validated cubic smoothing spline through the reports (module notes),
        evaluated on the clock; the input unchanged when it holds fewer than
        :data:`MIN_REPORTS` kinks or non-finite values.

    """
    x = np.asarray(chainage_m, dtype=np.float64)
    if x.ndim != 1 or not np.all(np.isfinite(x)):
        return x.copy()
    idx = report_indices(x)
    if idx.size < MIN_REPORTS:
        return x.copy()
    # the ends of the record (first and last sample) bound the spline's support
    idx = np.unique(np.concatenate(([0], idx, [x.size - 1])))
    t = np.arange(x.size) / float(fs_hz)
    spline = make_smoothing_spline(t[idx], x[idx])
    return spline(t)
