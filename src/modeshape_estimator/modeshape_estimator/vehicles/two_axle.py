"""
Mode shapes from a two-axle test vehicle: every accelerometer and the vehicle model together.

:func:`estimate_two_axle` takes the body and axle accelerometer streams, the wheels'
chainages and the vehicle model, and

1. reconstructs the contact-point acceleration under each wheel (road plus bridge,
   :func:`~.contact.wheel_contact_acceleration`, the vehicle's own dynamics removed) and
   cuts road pulses out of it (expansion joints, :mod:`.bumps`);
2. identifies the coupled bridge frequencies: with no given frequencies (or
   ``identify='auto'``) automatically, the vehicle's own modes kept out
   (:func:`~.identify.auto_frequencies`); otherwise with the paper's pipeline run on the
   front wheel's contact signal, or on the residual of step 3 on a rough road (search bands
   around the given coarse frequencies, e.g. the FE model's). A heavy vehicle whose own
   modes lie below a bridge mode raises it (the coupled modes repel): +4.7 % for mode 1
   under the 12 t truck on the paper's bridge; the shift from the given frequencies is
   reported;
3. estimates the shapes with a registered shape method at those frequencies, by default
   ``residual_ls`` (:mod:`modeshape_estimator.shapes.residual`): the rear wheel meets the
   road the front one met ``d / v`` earlier, so their residual keeps the bridge only.

With ``method='model'`` steps 2-3 are replaced by the model-based fit (:mod:`.model_fit`):
the loaded frequencies are the contact signal's spectral peaks near the given ones
(:func:`loaded_frequencies`), and the bridge's modes, driven by the wheel forces measured
through the vehicle model, are fitted to both wheels at once from half-sine shapes; it
returns the unloaded frequencies beside the loaded ones and a per-mode trust.

The shape methods of :mod:`modeshape_estimator.shapes` convert a sprung mass's
acceleration to its contact acceleration first. Here the signal is a contact acceleration
already, so they get :data:`PASS_THROUGH`, a sprung mass of vanishing mass, whose transfer
``1 - m w^2 / k`` is 1 to within 1e-12 below 100 Hz.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError, IdentificationError
from .. import identification as ident
from ..passage import Passage
from ..pipeline import estimate_shapes, PAPER_FALLBACK_BAND, paper_pipeline
from ..shapes import ModeShapes, passage_from_arrays, VehicleParams
from ..shapes.contact import band_limit_hz
from .bumps import without_bumps
from .identify import auto_frequencies, road_cancelled
from .contact import (as_two_axle, body_from_axles, body_point_acceleration,
                      wheel_contact_acceleration,
                      wheel_forces_n)
from .model_fit import fit_modes, shape_at, WheelRecord

__all__ = ['auto_start_frequencies', 'METHODS', 'PASS_THROUGH', 'TwoAxleEstimate',
           'WheelStreams', 'estimate_two_axle',
           'streams_from_simulation']

#: Sprung mass whose contact transfer is the identity (module notes)
PASS_THROUGH = VehicleParams(1e-15, 1.0, 0.0)

#: Shape methods that read only a contact signal (the force models need the sprung mass
#: that loads the deck, which a two-axle vehicle is not), and the model-based fit
METHODS = ('contact', 'contact_ls', 'residual_ls', 'model')


class WheelStreams(NamedTuple):
    """
    A two-axle vehicle's accelerometers on one clock (gravity removed, SI units).

    Attributes
    ----------
    fs_hz : float
        Sample rate, Hz.
    body_accel_m_s2 : ndarray (N, s)
        Body accelerometers.
    body_positions_m : tuple of float (s,)
        Their positions ahead of the centre of gravity, m.
    axle_accel_m_s2 : ndarray (N, 2) or None
        Front and rear axle accelerometers (None: from the body's balance).
    chainage_m : ndarray (N, 2)
        Chainage of the front and the rear wheel, m.
    speed_m_s : ndarray (N,)
        Speed, m/s.
    bridge_length_m : float
        Bridge length, m.

    """

    fs_hz: float
    body_accel_m_s2: np.ndarray
    body_positions_m: tuple
    axle_accel_m_s2: Optional[np.ndarray]
    chainage_m: np.ndarray
    speed_m_s: np.ndarray
    bridge_length_m: float


class TwoAxleEstimate(NamedTuple):
    """What :func:`estimate_two_axle` returns."""

    shapes: ModeShapes                  # signed shapes at positions_m (max |value| = 1)
    frequencies_hz: np.ndarray          # identified coupled frequencies, Hz
    given_frequencies_hz: np.ndarray    # the coarse ones given (e.g. FE), Hz
    frequency_shift: np.ndarray         # identified / given - 1
    contact_m_s2: np.ndarray            # (N, 2) contact accelerations, front and rear
    unloaded_frequencies_hz: Optional[np.ndarray] = None   # method 'model': the bridge alone
    fits: tuple = ()                    # method 'model': one model_fit.ModeFit per mode
    transients: tuple = ()              # notes on the road pulses cut (:mod:`.bumps`)
    identification: Any = None          # identify 'auto': the identify.AutoFrequencies


def streams_from_simulation(sim: Any, *, axle_sensors: bool = True,
                            body_sensors: bool = True) -> WheelStreams:
    """
    Return the :class:`WheelStreams` of a ``bridge_sim`` two-axle ``SimulationResult``.

    Parameters
    ----------
    sim : SimulationResult
        Uses ``sensors`` (body and axle accelerometers), ``chainage_m`` (N, 2),
        ``speed_m_s``, ``time_s``, ``gravity_m_s2`` and ``scenario`` (vehicle, bridge).
    axle_sensors : bool
        Use the axle accelerometers (False: the body ones only).
    body_sensors : bool
        Use the body accelerometers (False: the axle ones only, the body above each axle
        from them, :func:`~.contact.body_from_axles`).

    Returns
    -------
    WheelStreams

    Raises
    ------
    ConfigError
        If the run has no body accelerometer or not one axle sensor per axle.

    """
    v = as_two_axle(sim.scenario.vehicle)
    front = np.asarray(sim.chainage_m, dtype=np.float64)[:, 0]
    g = float(sim.gravity_m_s2)
    body, pos, axle = [], [], {}
    for s in sim.sensors:
        acc = np.asarray(s.specific_force_m_s2, dtype=np.float64) - g
        offset = float(np.median(front - np.asarray(s.chainage_m)))
        if s.mount == 'body':
            body.append(acc)
            pos.append(v.axles[0].position_m - offset)
        else:
            axle[int(np.argmin([abs(v.axles[0].position_m - offset - a.position_m)
                                for a in v.axles]))] = acc
    if not (body or not body_sensors) or (axle_sensors and sorted(axle) != [0, 1]):
        msg = (f'the run needs >= 1 body (body_sensors) and 2 axle (axle_sensors) '
               f'accelerometers, got {[(s.name, s.mount) for s in sim.sensors]}')
        raise ConfigError(msg)
    if not (axle_sensors or body_sensors):
        raise ConfigError('streams_from_simulation: body_sensors or axle_sensors must be True')
    t = np.asarray(sim.time_s, dtype=np.float64)
    if not body_sensors:
        body = list(body_from_axles(np.stack([axle[0], axle[1]], axis=1),
                                    1.0 / float(np.median(np.diff(t))), v).T)
        pos = [a.position_m for a in v.axles]
    return WheelStreams(1.0 / float(np.median(np.diff(t))), np.stack(body, axis=1),
                        tuple(pos),
                        np.stack([axle[0], axle[1]], axis=1) if axle_sensors else None,
                        np.asarray(sim.chainage_m, dtype=np.float64)[:, :2],
                        np.asarray(sim.speed_m_s, dtype=np.float64),
                        float(sim.scenario.bridge.length_m))


def contact_passage(streams: WheelStreams, vehicle: Any, lowpass_hz: float) -> tuple:
    """
    Return (passage, contact accelerations (N, 2)) of the two wheels.

    The passage carries the contact accelerations as its (N, 2) samples and the wheels'
    chainages, entry and exit at the front wheel's crossing of 0 and L.
    """
    v = as_two_axle(vehicle)
    b = body_point_acceleration(streams.body_accel_m_s2, streams.body_positions_m,
                                [a.position_m for a in v.axles])
    u = wheel_contact_acceleration(b, streams.fs_hz, v, axle_accel_m_s2=streams.axle_accel_m_s2,
                                   lowpass_hz=lowpass_hz)
    x = np.asarray(streams.chainage_m, dtype=np.float64)
    length = float(streams.bridge_length_m)
    entry = int(np.searchsorted(x[:, 0], 0.0))
    exit_ = int(np.searchsorted(x[:, 0], length, side='right'))
    p = passage_from_arrays(streams.fs_hz, u, x, streams.speed_m_s, entry, exit_, length,
                            source='two_axle')
    return p, u


def estimate_two_axle(streams: WheelStreams, vehicle: Any, *,
                      frequencies_hz: Optional[Sequence[float]] = None, n_modes: int = 3,
                      positions_m: Optional[ArrayLike] = None, method: str = 'residual_ls',
                      identify: Optional[str] = 'front', search: float = 0.1,
                      gravity_m_s2: float = 9.81,
                      cancel_road: Optional[bool] = None,
                      subtract_fitted: bool = True) -> TwoAxleEstimate:
    """
    Estimate the bridge's mode shapes from a two-axle vehicle's accelerometers (module notes).

    Parameters
    ----------
    streams : WheelStreams
        The accelerometers and the wheels' chainages (:func:`streams_from_simulation`).
    vehicle : TwoAxleParams, mapping or TwoAxleVehicle-like
        The vehicle model (the scenario's ``vehicle:`` block).
    frequencies_hz : sequence of float, optional
        Coarse bridge frequencies, Hz, one per mode, ascending (e.g. the FE model's); None:
        ``n_modes`` found with ``identify='auto'``.
    n_modes : int
        Number of modes found without ``frequencies_hz``.
    positions_m : array_like, optional
        Chainages of the shape samples, m (default 21 nodes from 0 to L).
    method : str
        One of :data:`METHODS`: ``residual_ls`` uses both wheels (the road cancels),
        ``model`` fits the bridge model to both wheels (module notes; its shapes'
        ``amplitudes`` are ``|psi|``, kg^-1/2, and ``frequencies_hz`` the unloaded ones), the
        others the front wheel's contact signal.
    identify : {'front', 'residual', 'auto'} or None
        Identify the coupled frequencies in bands around ``frequencies_hz`` on the front
        wheel's contact signal or the wheels' residual (road cancelled); 'auto' with no bands
        (:func:`~.identify.auto_frequencies`); None: ``frequencies_hz`` start the fit.
    search : float
        ``method='model'``: relative half-width of the unloaded frequency's search
        (:func:`~.model_fit.fit_modes`).
    gravity_m_s2 : float
        ``method='model'``: gravity for the static wheel loads, m/s^2.
    cancel_road : bool, optional
        ``method='model'``: fit the front minus the rear wheel at the same chainage (a rough
        road cancels; constant speed); None: if 'auto' found a road.
    subtract_fitted : bool
        ``method='model'``: :func:`~.model_fit.fit_modes`'s (each mode fitted is taken from
        the later bands), except on a record with road pulses cut out (the fitted modes'
        response is not cut like the record there).

    Returns
    -------
    TwoAxleEstimate

    Raises
    ------
    ConfigError
        For a bad vehicle, streams, method or frequencies.
    EstimatorError
        If the record does not hold the crossing (IdentificationError: no peaks for 'auto').

    """
    _check_method(method, identify)
    auto = None
    if frequencies_hz is None or identify == 'auto':
        identify = 'auto'
        auto, frequencies_hz = _auto_start(streams, vehicle, frequencies_hz, n_modes)
    given = _given(frequencies_hz)
    pos = (np.linspace(0.0, float(streams.bridge_length_m), 21) if positions_m is None
           else np.asarray(positions_m, dtype=np.float64))
    freqs = auto.frequencies_hz if identify == 'auto' else given
    lp = band_limit_hz(streams.fs_hz, np.r_[given, freqs])
    passage, u, cut = without_bumps(*contact_passage(streams, vehicle, lp), vehicle, lp)
    if identify == 'auto':
        cancel_road = auto.source == 'residual' if cancel_road is None else cancel_road
    elif identify is not None:
        freqs = _banded_frequencies(u, passage, given, pos, lp, identify, method)
    if method == 'model':
        est = _model_estimate(streams, vehicle, u, freqs, given, pos, cut, search=search,
                              gravity_m_s2=gravity_m_s2, cancel_road=bool(cancel_road),
                              subtract_fitted=subtract_fitted)
    else:
        est = TwoAxleEstimate(estimate_shapes(method, passage, PASS_THROUGH, freqs, pos),
                              freqs, given, freqs / given - 1.0, u, transients=cut)
    return est._replace(identification=auto)


def _given(frequencies_hz):
    given = np.array([float(f) for f in frequencies_hz])
    if given.size == 0 or not np.all(given > 0):
        msg = f'frequencies_hz={frequencies_hz!r} must hold positive values'
        raise ConfigError(msg)
    return given


def _check_method(method, identify):
    if method not in METHODS or identify not in ('front', 'residual', 'auto', None):
        msg = (f'method={method!r} / identify={identify!r} is not one of '
               f'{", ".join(METHODS)} / front, residual, auto, None for a two-axle vehicle')
        raise ConfigError(msg)


def auto_start_frequencies(streams: WheelStreams, vehicle: Any, n_modes: int = 3) -> np.ndarray:
    """
    Return the loaded bridge frequencies of one crossing found with no search bands, Hz.

    What ``identify='auto'`` starts from (:func:`~.identify.auto_frequencies` on the
    wheels' contact signals, road pulses cut, the vehicle's own modes kept out).

    Raises
    ------
    IdentificationError
        If fewer than ``n_modes`` are found.

    """
    return _auto_start(streams, vehicle, None, n_modes)[1]


def _auto_start(streams, vehicle, frequencies_hz, n_modes):
    """Return (AutoFrequencies, the given frequencies or those found) of ``identify='auto'``."""
    lp = 0.4 * streams.fs_hz
    passage, u, _ = without_bumps(*contact_passage(streams, vehicle, lp), vehicle, lp)
    n = n_modes if frequencies_hz is None else len(frequencies_hz)
    auto = auto_frequencies(u, passage, vehicle, n)
    if auto.frequencies_hz.size != n:
        msg = (f'found {auto.frequencies_hz.size} of {n} modes automatically '
               f'({list(np.round(auto.frequencies_hz, 4))} Hz)')
        raise IdentificationError(msg)
    return auto, auto.frequencies_hz if frequencies_hz is None else frequencies_hz


def _banded_frequencies(u, passage, given, pos, lp, identify, method):
    """Coupled frequencies in search bands around ``given`` ('front' or 'residual')."""
    sig = u[:, 0] if identify == 'front' else road_cancelled(u, passage)
    if method == 'model':
        return loaded_frequencies(sig, passage, given)
    res = paper_pipeline(passage, given, pos, accel_m_s2=sig, auto=False, max_hz=lp)[0]
    if len(res.modes) == given.size:
        return np.array([m.frequency_hz for m in res.modes])
    return given


def loaded_frequencies(accel_m_s2: np.ndarray, passage: Passage,
                       given_hz: np.ndarray) -> np.ndarray:
    """
    Return the spectral peaks of a contact signal over the crossing near ``given_hz``, Hz.

    The strongest maximum within +/- ``PAPER_FALLBACK_BAND`` of each given frequency
    (:func:`~modeshape_estimator.identification.pick_bridge_peaks` in search bands): the
    loaded frequencies that start the model-based fit.
    """
    i0, i1 = passage.entry_index, passage.exit_index
    spec = ident.amplitude_spectrum(accel_m_s2[i0:i1], passage.fs_hz)
    speed = passage.bridge_length_m / max((i1 - i0) / passage.fs_hz, 1e-9)
    merge = ident.merge_distance_hz(given_hz.size, speed, passage.bridge_length_m,
                                    spec.resolution_hz)
    bands = [(f * (1.0 - PAPER_FALLBACK_BAND), f * (1.0 + PAPER_FALLBACK_BAND))
             for f in given_hz]
    picks = ident.pick_bridge_peaks(spec, given_hz.size, min_hz=bands[0][0],
                                    max_hz=bands[-1][1], merge_hz=merge, search_bands=bands)
    return np.array(picks.frequencies_hz, dtype=np.float64)


def _model_estimate(streams, vehicle, u, freqs, given, pos, cut, *, search, gravity_m_s2,
                    cancel_road, subtract_fitted):
    """
    Fit the bridge model to both wheels (``method='model'``, :mod:`.model_fit`).

    ``subtract_fitted``: a lower mode's response inside a higher one's band (a rough road
    drives it there too) is taken out before the higher mode is fitted; not where road
    pulses were cut (``cut``), whose samples the modes' predicted response still holds
    (the 12 t truck over 10 mm joints: mode 3's paper MAC 0.9935 with it, 0.9997 without).
    """
    length = float(streams.bridge_length_m)
    starts = np.array([np.sin((k + 1) * np.pi * pos / length) for k in range(given.size)])
    force = wheel_forces_n(streams.body_accel_m_s2, streams.body_positions_m, streams.fs_hz,
                           vehicle, axle_accel_m_s2=streams.axle_accel_m_s2,
                           gravity_m_s2=gravity_m_s2)
    rec = WheelRecord(float(streams.fs_hz), np.asarray(streams.chainage_m, dtype=np.float64),
                      force, u, length)
    fits = fit_modes(rec, freqs, starts, pos, search=search, cancel_road=cancel_road,
                     subtract_fitted=bool(subtract_fitted) and not cut)
    psi = np.array([shape_at(fit, pos, length) for fit in fits])
    sign = np.where(np.sum(psi * starts, axis=1) < 0.0, -1.0, 1.0)[:, None]
    peak = np.max(np.abs(psi), axis=1, keepdims=True)
    shapes = sign * psi / np.where(peak > 0, peak, 1.0)
    unloaded = np.array([fit.frequency_hz for fit in fits])
    ms = ModeShapes('model', pos, unloaded, shapes, np.abs(psi))
    return TwoAxleEstimate(ms, freqs, given, freqs / given - 1.0, u, unloaded, fits, cut)
