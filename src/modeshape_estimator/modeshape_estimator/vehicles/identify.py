"""
Bridge frequencies from a two-axle vehicle's contact signals, with no search bands.

:func:`auto_frequencies` finds the first ``n_modes`` coupled (loaded) bridge frequencies in
the contact accelerations of the two wheels (:func:`~.two_axle.contact_passage`), with no
coarse frequencies given:

* **vehicle's own modes kept out.** The vehicle's modes (bounce, pitch, axle hop) come from
  the eigen-analysis of its model on rigid ground, tyres included (:func:`vehicle_modes`:
  the damped eigenvalues of ``M q'' + C q' + K q = 0`` for heave, pitch and the two axles).
  Its wheel forces at those frequencies drive the deck, whose forced response shows a peak
  there; each is excluded over its half-power half-width ``zeta f`` plus the spectral
  window's main-lobe half-width ``2 / T`` (``T`` the crossing time), :func:`vehicle_bands`.
* **road or not, from the data.** The front wheel's contact signal holds the bridge plus
  the road; the residual ``r`` (front minus rear wheel at the same chainage,
  :func:`~modeshape_estimator.shapes.residual.residual_signal`) cancels the road and keeps
  the bridge through ``1 - exp(-i w d / v)`` (``d`` the wheelbase, ``v`` the speed), of
  magnitude ``|H(f)| = 2 |sin(pi f d / v)|``: zero at ``f = k v / d``
  (:func:`residual_transfer`). The residual's spectrum over ``max(|H|, H_FLOOR)`` is the
  bridge's alone; over the bins where ``|H| >= 1/2`` the front's spectrum's energy over that
  one (``road_ratio``, in amplitude) tells whether a road adds to the bridge. The transfer
  applies at a mode's carrier, not at each bin of its lobe, so a lobe next to a zero is
  undone only up to ``1 / H_FLOOR``: a bridge alone stays below that ratio
  (:data:`ROAD_RATIO`), and only a road lifts it above.
* **peaks.** :func:`~modeshape_estimator.identification.pick_bridge_peaks` (local SNR,
  dominance within 20 % and one mode's lobe, ``merge_distance_hz``) above one lobe's width,
  outside the vehicle's bands, the first ``n_modes`` in ascending order. Without a road on
  the front wheel's spectrum (no zeros; ``min_snr`` 20). With one on the residual's own
  spectrum at ``WEAK_SNR``: a mode next to a zero of ``H`` is attenuated there but keeps its
  lobe (split around the zero, within one lobe of the mode: where the model fit's scan,
  :func:`~.model_fit.fit_modes`, starts), while the spectrum over ``|H|`` would boost the
  road's leftovers at each zero into lines of their own.

No rclpy here, and no bridge_sim: the vehicle is the model object given.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Optional

import numpy as np
from scipy import linalg

from .. import identification as ident
from ..errors import ConfigError
from ..passage import Passage
from ..shapes.residual import residual_signal
from .contact import as_two_axle, rigid_ground_matrices

__all__ = ['AutoFrequencies', 'auto_frequencies', 'H_FLOOR', 'residual_transfer',
           'road_cancelled', 'ROAD_RATIO', 'vehicle_bands', 'vehicle_modes', 'VehicleMode']

#: Smallest residual transfer ``|H|`` undone (a zero's neighbourhood boosted at most 4x)
H_FLOOR = 0.25

#: Front-over-residual ratio (amplitude, over the bins where ``|H| >= 1/2``) above which a
#: road is taken to be present: the most a bridge alone reaches, ``1 / H_FLOOR`` (module notes)
ROAD_RATIO = 1.0 / H_FLOOR


class VehicleMode(NamedTuple):
    """One mode of the vehicle on rigid ground: damped frequency (Hz) and damping ratio."""

    frequency_hz: float
    damping_ratio: float


class AutoFrequencies(NamedTuple):
    """What :func:`auto_frequencies` returns."""

    frequencies_hz: np.ndarray      # loaded bridge frequencies, ascending, Hz
    source: str                     # 'front' or 'residual'
    road_ratio: float               # front over residual-over-|H| amplitude (energy), 1
    vehicle: tuple                  # of VehicleMode
    excluded_hz: tuple              # (lo, hi) bands kept out, Hz
    warnings: tuple


def vehicle_modes(vehicle: Any) -> tuple:
    """
    Return the vehicle's modes on rigid ground (heave, pitch, two axles; tyres included).

    Parameters
    ----------
    vehicle : TwoAxleParams or anything :func:`~.contact.as_two_axle` reads
        The vehicle model.

    Returns
    -------
    tuple of VehicleMode
        Ascending in frequency; the damped frequency ``|Im lambda| / 2 pi`` and the damping
        ratio ``-Re lambda / |lambda|`` of each underdamped eigenvalue pair.

    """
    mass, damp, stiff = rigid_ground_matrices(vehicle)
    minv = np.linalg.inv(mass)
    state = np.block([[np.zeros((4, 4)), np.eye(4)], [-minv @ stiff, -minv @ damp]])
    lam = linalg.eigvals(state)
    lam = lam[lam.imag > 0]
    return tuple(sorted(VehicleMode(float(x.imag / (2 * np.pi)), float(-x.real / abs(x)))
                        for x in lam))


def vehicle_bands(modes: tuple, resolution_hz: float) -> tuple:
    """
    Return the (lo, hi) bands kept out around the vehicle's modes, Hz (module notes).

    Parameters
    ----------
    modes : tuple of VehicleMode
        The vehicle's modes (:func:`vehicle_modes`).
    resolution_hz : float
        ``1 / T`` of the crossing, Hz.

    Returns
    -------
    tuple of (float, float)
        ``f +/- (zeta f + 2 / T)`` per mode.

    """
    return tuple(ident.exclusion_band(m.frequency_hz,
                                      m.damping_ratio * m.frequency_hz + 2.0 * resolution_hz)
                 for m in modes)


def residual_transfer(freq_hz: np.ndarray, speed_m_s: float, wheelbase_m: float) -> np.ndarray:
    """
    Return ``|1 - exp(-i w d / v)| = 2 |sin(pi f d / v)|``, the residual's bridge transfer.

    Parameters
    ----------
    freq_hz : ndarray
        Frequencies, Hz.
    speed_m_s, wheelbase_m : float
        Speed ``v`` and wheelbase ``d``.

    Returns
    -------
    ndarray
        ``|H(f)|``, zero at ``f = k v / d``.

    """
    return 2.0 * np.abs(np.sin(np.pi * np.asarray(freq_hz) * wheelbase_m / speed_m_s))


def road_cancelled(u: np.ndarray, passage: Passage) -> np.ndarray:
    """
    Return the front minus the rear wheel at the same chainage (the road cancelled).

    Parameters
    ----------
    u : ndarray (N, 2)
        Contact accelerations of the front and the rear wheel, m/s^2.
    passage : Passage
        Their passage (chainages (N, 2) of both wheels).

    Returns
    -------
    ndarray (N,)
        :func:`~modeshape_estimator.shapes.residual.residual_signal`, zero where the rear
        wheel's record does not reach the front wheel's chainage.

    """
    r, _, ok = residual_signal(u, passage.chainage_m, passage.fs_hz)
    return np.where(ok, r, 0.0)


def _spectra(u, passage, wheelbase_m):
    """Front and residual spectra over the crossing, the speed and ``|H|`` on their grid."""
    i0, i1 = passage.entry_index, passage.exit_index
    r = road_cancelled(u, passage)
    front = ident.amplitude_spectrum(u[i0:i1, 0], passage.fs_hz)
    resid = ident.amplitude_spectrum(r[i0:i1], passage.fs_hz)
    speed = passage.bridge_length_m / max((i1 - i0) / passage.fs_hz, 1e-9)
    return front, resid, speed, residual_transfer(front.freq_hz, speed, wheelbase_m)


def auto_frequencies(u: np.ndarray, passage: Passage, vehicle: Any, n_modes: int, *,
                     max_hz: Optional[float] = None) -> AutoFrequencies:
    """
    Return the first ``n_modes`` loaded bridge frequencies, no search bands (module notes).

    Parameters
    ----------
    u : ndarray (N, 2)
        Contact accelerations of the front and the rear wheel (:func:`~.two_axle.contact_passage`).
    passage : Passage
        The crossing (entry and exit of the front wheel, both wheels' chainages).
    vehicle : TwoAxleParams or anything :func:`~.contact.as_two_axle` reads
        The vehicle model.
    n_modes : int
        Number of bridge modes sought (>= 1).
    max_hz : float, optional
        Top of the search, Hz (default ``0.4 fs``).

    Returns
    -------
    AutoFrequencies

    Raises
    ------
    ConfigError
        If ``n_modes`` < 1.
    IdentificationError
        If no peak is found.

    """
    if int(n_modes) != n_modes or n_modes < 1:
        msg = f'n_modes={n_modes!r} must be an integer >= 1'
        raise ConfigError(msg)
    v = as_two_axle(vehicle)
    front, resid, speed, h = _spectra(np.asarray(u, dtype=np.float64), passage,
                                      v.wheelbase_m)
    top = float(max_hz) if max_hz is not None else 0.4 * passage.fs_hz
    merge = ident.merge_distance_hz(int(n_modes), speed, passage.bridge_length_m,
                                    front.resolution_hz)
    sel = (front.freq_hz >= merge) & (front.freq_hz <= top) & (h >= 0.5)
    bridge = resid.amplitude / np.maximum(h, H_FLOOR)
    ratio = float(np.sqrt(np.sum(front.amplitude[sel] ** 2)
                          / max(np.sum(bridge[sel] ** 2), 1e-300)))
    source = 'front' if ratio < ROAD_RATIO else 'residual'
    modes = vehicle_modes(v)
    bands = vehicle_bands(modes, front.resolution_hz)
    if source == 'front':
        picks = ident.pick_bridge_peaks(front, int(n_modes), min_hz=merge, max_hz=top,
                                        merge_hz=merge, exclude=bands)
    else:
        # the residual's own spectrum: over |H| its road leftovers next to a zero of H
        # would be boosted into lines of their own; a mode next to a zero keeps its lobe
        # (split, within one lobe of the mode, where the model fit's scan starts)
        picks = ident.pick_bridge_peaks(resid, int(n_modes), min_hz=merge, max_hz=top,
                                        merge_hz=merge, exclude=bands, min_snr=ident.WEAK_SNR)
    note = (f'automatic frequencies from the {source} spectrum (front over road-cancelled '
            f'residual {ratio:.3g}, a road above {ROAD_RATIO:.3g}); vehicle modes kept out: '
            + ', '.join(f'{m.frequency_hz:.3g} Hz' for m in modes))
    return AutoFrequencies(np.array(picks.frequencies_hz, dtype=np.float64), source, ratio,
                           modes, bands, tuple(picks.warnings) + (note,))
