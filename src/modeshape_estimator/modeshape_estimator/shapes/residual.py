"""
Two sprung masses on one wheel path: the residual, which cancels the road.

The second mass's contact acceleration is read at the instant it stood where the first
one is (chainage domain, measured positions) and subtracted. The road's contribution, a
function of chainage only, cancels; the bridge part ``phi(x) (q(t) - q(t + tau))`` with
``tau = d / v`` keeps the shape times the known factor ``1 - exp(i w tau)`` (magnitude
``2 |sin(w d / (2 v))|``, :func:`spacing_factor`), which is divided out (complex) sample
by sample. Choose ``d`` so that no mode sits on a zero of the factor
(:func:`recommend_spacing`). ``residual_ls`` demodulates the residual by the regression
(:mod:`.regression`); ``residual_fm`` by the force model (:mod:`.force_model`).

Measured (ISO class A, 2 m/s, masses 0.725 m apart, 10 roads): ``residual_ls`` median
0.89 / 0.82 / 1.0000 (modes 1-2 are pumped by the road along the crossing, which only the
force model explains). Peaks picked automatically on the residual are right on 7 of 10
roads only, so the FE (or smooth-road) frequencies are given.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import interpolate

from ..errors import ConfigError
from .contact import band_limit_hz, contact_acceleration
from .regression import Preprocessed, regress_modes
from .registry import register, RawShapes, ShapeRequest

__all__ = ['recommend_spacing', 'residual_preprocessed', 'residual_signal',
           'spacing_factor']


def spacing_factor(f_hz: ArrayLike, spacing_m: ArrayLike, speed_m_s: float) -> np.ndarray:
    """Return ``2 |sin(pi f d / v)|``, the bridge part's gain in the residual of two masses."""
    return 2.0 * np.abs(np.sin(np.pi * np.asarray(f_hz) * spacing_m / speed_m_s))


def recommend_spacing(frequencies_hz: ArrayLike, speed_m_s: float, *, min_m: float = 0.5,
                      max_m: float = 6.0, frequency_uncertainty: float = 0.02,
                      step_m: float = 0.005) -> tuple:
    """
    Spacing in ``[min_m, max_m]`` whose worst :func:`spacing_factor` over the modes is best.

    Each mode's factor is taken at its worst over ``f (1 +/- frequency_uncertainty)``
    (speed errors act the same way), so that no mode lands near a zero of the factor.
    Returns (spacing_m, worst factor).
    """
    d = np.arange(min_m, max_m + 0.5 * step_m, step_m)
    worst = np.full(d.shape, np.inf)
    for f in np.atleast_1d(frequencies_hz):
        for r in np.linspace(-frequency_uncertainty, frequency_uncertainty, 9):
            worst = np.minimum(worst, spacing_factor(f * (1 + r), d, speed_m_s))
    k = int(np.argmax(worst))
    return float(d[k]), float(worst[k])


def residual_signal(signals: ArrayLike, chainage_m: ArrayLike, fs_hz: float) -> tuple:
    """
    Residual of two sprung masses on one wheel path, in the first one's clock.

    Parameters
    ----------
    signals : ndarray (N, 2)
        Contact accelerations (or any signal that is a function of chainage plus a bridge
        part) of the leading (column 0) and trailing (column 1) mass.
    chainage_m : ndarray (N, 2)
        Their measured chainages.
    fs_hz : float
        Sample rate, Hz.

    Returns
    -------
    (ndarray, ndarray, ndarray)
        ``r(t) = s0(t) - s1(t1(x0(t)))``; the delay ``tau(t) = t1(x0(t)) - t`` (s); and a
        mask of the samples where the trailing mass's record covers ``x0(t)``.

    """
    s = np.asarray(signals, dtype=np.float64)
    x = np.asarray(chainage_m, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] < 2 or x.shape != s.shape:
        msg = f'residual needs signals and chainages of shape (N, 2), got {s.shape}, {x.shape}'
        raise ConfigError(msg)
    n = s.shape[0]
    idx = np.arange(n, dtype=np.float64)
    x1 = np.maximum.accumulate(x[:, 1])
    x1 = x1 + idx * 1e-12 * max(1.0, float(np.ptp(x1)))
    ok = (x[:, 0] >= x1[0]) & (x[:, 0] <= x1[-1])
    at = np.interp(x[:, 0], x1, idx)
    spline = interpolate.CubicSpline(idx, s[:, 1])
    r = s[:, 0] - spline(at)
    tau = (at - idx) / fs_hz
    return r, tau, ok


# ---------------------------------------------------------------------------------------


def residual_preprocessed(req: ShapeRequest) -> Preprocessed:
    """
    Return the residual of columns 0 and 1 of ``req``'s passage as the signal to demodulate.

    :func:`residual_signal` of the two contact accelerations (low-passed at
    :func:`~.contact.band_limit_hz`), with ``gain(f) = 1 - exp(i 2 pi f tau(t))``.

    Raises
    ------
    ConfigError
        If the passage does not carry two sprung masses.

    """
    p = req.passage
    acc = np.asarray(p.accel_m_s2, dtype=np.float64)
    x = np.asarray(p.chainage_m, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[1] < 2 or x.ndim != 2:
        msg = (f'method {req.method!r} needs two sprung masses: accel_m_s2 and chainage_m of '
               f'shape (N, 2), got {acc.shape} and {x.shape}')
        raise ConfigError(msg)
    lp = band_limit_hz(p.fs_hz, req.frequencies_hz)
    u = contact_acceleration(acc[:, :2], p.fs_hz, req.vehicle, lowpass_hz=lp)
    r, tau, ok = residual_signal(u, x[:, :2], p.fs_hz)

    def gain(f_hz):
        return 1.0 - np.exp(2j * np.pi * f_hz * tau)
    r = np.where(ok, r - (np.mean(r[ok]) if np.any(ok) else 0.0), 0.0)
    return Preprocessed(r, gain, ok)


@register('residual_ls', summary='residual of two sprung masses, regression',
          description='residual of two sprung masses (road cancels), regression', masses=2)
def residual_ls(req: ShapeRequest) -> RawShapes:
    """Return the regression shapes of the residual of two sprung masses."""
    return regress_modes(req, residual_preprocessed(req))
