"""
The estimator: one passage in, frequencies and signed mode shapes out.

``estimate(passage, config=None, reference=None, *, positions_m=None) -> EstimationResult``

The front door: the paper's pipeline (:mod:`.baseline`) identifies the frequencies and
estimates the shapes; then ``config.method`` is dispatched to the shape registry
(:mod:`.shapes`), whose method recomputes the shapes from the same passage starting from
those frequencies (``paper``, the default, keeps the baseline's). :func:`estimate_shapes`
runs one shape method from given coarse frequencies (studies, offline two-mass methods).

Steps of the baseline (details in the modules named):

1. ``passage.require_complete()`` - partial or rejected passages raise their typed error.
2. Spectrum of the bridge part and peak picking of ``config.modes`` bridge frequencies,
   the vehicle frequency kept out (given, or identified from the off-bridge margins)
   (:mod:`.identification`).
3. Per mode (at a reduced sample rate, >= 10 samples per period of the band edge): pass
   band from the physics rule, zero-phase Butterworth band-pass of the long record
   (margins included; continued with the vehicle's response faded out where they are
   short), analytic signal, carrier fit from the squared analytic signal (removes the
   ``n v / 2L`` bias of the spectrum peak and follows the frequency drift the test vehicle
   itself causes), band-pass again around the fitted frequency, then once more with the
   odd mirror image of the component added outside the bridge (``end_mirror``: the shape
   of a supported deck passes through zero at the supports), signed component by
   demodulation with the fitted carrier phase, corrected by the measured phase of the
   component along the bridge (``track_phase``: other vehicles on the deck shift the
   frequency and the phase of the free vibration; :func:`.envelope.tracked_phase`).
   A mode's component must vanish at the supports (``support_check``): a peak whose
   component does not (level > ``SUPPORT_LEVEL_MAX`` of its maximum before the mirror) is
   a forced line (road, vehicle, an FE deck's element passing) and is replaced by the
   next peak, with a warning. A component whose two halves carry very different energy
   (``half_energy_ratio`` outside [0.5, 2]) is reported: the bridge vibration decayed
   (damping) or changed (traffic) during the passage.
4. Time to chainage with the measured (interpolated) chainage of each sample; shape and raw
   envelope sampled at ``positions_m`` (default ``config.grid_points`` nodes from 0 to L);
   shape normalised (max |value| = 1, first lobe positive).
5. MAC and the paper's Eq. 39 measure against ``reference`` (a
   :class:`~modeshape_estimator.reference.ReferenceModes` or an array of shapes at
   ``positions_m``, one row per mode), when given.
6. ``amplitude_steps`` (default): when some mode's phase turns against the carrier model
   (other vehicles left or entered the deck), the shapes are refitted with a modal
   amplitude that steps at those events, found jointly over the modes (:mod:`.events`);
   the note in the warnings gives the step times (:mod:`.steps`).
7. ``method`` other than ``paper``: the registered shape method's shapes replace the
   baseline's (frequencies, envelopes and MACs recomputed); a warning names the method.

The crossing speed used by the rules is ``L / (exit - entry)`` from the passage's crossing
stamps (the mean speed over the bridge). ``ModeResult.frequency_hz`` is the mean frequency
during the crossing (the paper's identified frequency); ``unloaded_frequency_hz`` the fit's
extrapolation to the vehicle standing at a node (the bridge alone; less robust on short
passages); ``frequency_shift_hz`` the rise where the shape peaks.

Cost: ~35 ms of CPU for a 15,000-sample passage with 3 modes (``make bench``; the
tracked phase adds ~3 ms); 0.25-0.7 s more when the step fit runs (traffic; see
:mod:`.events`).

:class:`EstimatorConfig` fields are ROS parameters (``driveby_common.config.param``:
description and range); the passage cutter's options are nested under ``passage.``.
"""
import dataclasses
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from . import shapes
from .baseline import estimate_paper, SUPPORT_LEVEL_MAX
from .config import EstimatorConfig, METHOD_CHOICES
from .errors import ConfigError, IdentificationError
from .passage import Passage, PassageBuffer
from .reference import mac, paper_mac, ReferenceModes
from .result import EstimationResult
from .shapes.inputs import as_vehicle, check_passage, sensor_passage, VehicleParams

__all__ = ['EstimatorConfig', 'apply_method', 'estimate', 'estimate_shapes',
           'make_passage_buffer', 'METHOD_CHOICES', 'paper_pipeline', 'SUPPORT_LEVEL_MAX']

#: The method whose shapes are the baseline's own (no second estimate)
BASELINE_METHOD = 'paper'
#: Search bands of the paper baseline when its automatic peak picking fails: +/- this
#: fraction around the given frequencies (as ``make reproduce`` does on the rough road)
PAPER_FALLBACK_BAND = 0.1


def make_passage_buffer(config: EstimatorConfig, *, source: str = 'live') -> PassageBuffer:
    """Return a :class:`~modeshape_estimator.passage.PassageBuffer` for ``config``."""
    return PassageBuffer(bridge_length_m=config.bridge_length_m, config=config.passage,
                         source=source)


def estimate(passage: Passage, config: Optional[EstimatorConfig] = None,
             reference: Union[ReferenceModes, ArrayLike, None] = None, *,
             positions_m: Optional[ArrayLike] = None) -> EstimationResult:
    """
    Estimate frequencies and mode shapes from one complete passage.

    Parameters
    ----------
    passage : Passage
        From :func:`~modeshape_estimator.passage.extract_passages` or a PassageBuffer.
    config : EstimatorConfig, optional
        Defaults if None; ``config.method`` names the shape method (:mod:`.shapes`).
    reference : ReferenceModes or array_like, optional
        Reference shapes for MAC (array: shape (n_ref_modes, len(positions_m))).
    positions_m : array_like, optional
        Chainages of the shape samples (default ``config.grid_points`` from 0 to L).

    Returns
    -------
    EstimationResult

    Raises
    ------
    PartialPassageError, VehicleMotionError, InsufficientDataError
        For a passage that is not complete.
    IdentificationError
        If no bridge frequency is found.
    ConfigError
        For settings that do not fit the passage (e.g. above Nyquist).

    """
    cfg = config if config is not None else EstimatorConfig()
    result = estimate_paper(passage, cfg, reference, positions_m=positions_m)
    if cfg.method == BASELINE_METHOD:
        return result
    vehicle = VehicleParams(cfg.vehicle_mass_kg, cfg.vehicle_stiffness_n_m,
                            cfg.vehicle_damping_n_s_m)
    return apply_method(result, cfg.method, passage, vehicle)


def apply_method(result: EstimationResult, method: str, passage: Passage, vehicle: Any, *,
                 mode_numbers: Optional[Sequence[int]] = None, zeta: Optional[float] = None,
                 band_factor: Optional[float] = None) -> EstimationResult:
    """
    Replace the shapes of a baseline ``EstimationResult`` by those of ``method``.

    The baseline identifies and refines the frequencies; ``method`` (a registered shape
    method) recomputes every mode's shape at the result's positions from the same passage,
    starting from those frequencies. Frequencies become the method's, ``envelope`` its raw
    amplitude, ``mac`` / ``paper_mac`` are recomputed against each mode's
    ``reference_shape``; a warning names the method. For ``'paper'`` (or a result without
    modes) the result is returned unchanged.

    Parameters
    ----------
    result : EstimationResult
        The baseline's result for ``passage``.
    method : str
        A registered shape method.
    passage : Passage
        The passage the result came from.
    vehicle : VehicleParams or SprungMass-like
        The sensor's sprung mass (read only by the methods that need it).
    mode_numbers, zeta, band_factor
        As :func:`estimate_shapes` (None: the baseline's mode numbers, fitted damping,
        the default band).

    Returns
    -------
    EstimationResult

    Raises
    ------
    ConfigError
        For an unknown method or a vehicle the method cannot use.

    """
    spec = shapes.get(method)
    if spec.name == BASELINE_METHOD or not result.modes:
        return result
    check_passage(passage)
    pos = np.asarray(result.modes[0].positions_m, dtype=np.float64)
    freqs = tuple(m.frequency_hz for m in result.modes)
    req = shapes.ShapeRequest(spec.name, passage,
                              as_vehicle(vehicle) if spec.needs_vehicle else None, freqs,
                              pos, mode_numbers, zeta, band_factor, None,
                              _baseline_runner(passage, freqs, pos, result))
    ms = shapes.run(spec, req)
    modes = []
    for k, m in enumerate(result.modes):
        shape = ms.shapes[k]
        upd = dict(shape=tuple(float(v) for v in shape),
                   envelope=tuple(float(v) for v in ms.amplitudes[k]),
                   frequency_hz=float(ms.frequencies_hz[k]))
        if m.reference_shape is not None:
            ref = np.asarray(m.reference_shape, dtype=np.float64)
            upd.update(mac=mac(shape, ref), paper_mac=paper_mac(shape, ref))
        modes.append(dataclasses.replace(m, **upd))
    note = f'shapes by method {spec.name!r}: {spec.description}'
    return dataclasses.replace(result, modes=tuple(modes),
                               warnings=tuple(result.warnings) + (note,))


def estimate_shapes(method: str, passage: Passage, vehicle: Any,
                    frequencies_hz: Sequence[float], positions_m: ArrayLike, *,
                    mode_numbers: Optional[Sequence[int]] = None,
                    zeta: Optional[float] = None, band_factor: Optional[float] = None,
                    start_shapes: Optional[Sequence[Callable]] = None) -> shapes.ModeShapes:
    """
    Estimate signed mode shapes of one passage with ``method`` from coarse frequencies.

    Parameters
    ----------
    method : str
        A registered shape method (:func:`modeshape_estimator.shapes.names`).
    passage : Passage
        The passage (margins optional; the two-mass methods need (N, 2) columns, e.g.
        :func:`modeshape_estimator.shapes.passage_from_arrays`).
    vehicle : VehicleParams or SprungMass-like
        The instrumented sprung mass (both masses of the two-mass methods alike).
    frequencies_hz : sequence of float
        Coarse bridge frequencies (identified), Hz, one per mode, ascending.
    positions_m : array_like
        Chainages at which to return the shapes, m.
    mode_numbers : sequence of int, optional
        Half-waves of each mode over the crossing (pass-band rule, ``S_n``); default 1..M.
    zeta : float, optional
        Bridge damping ratio for the force-model methods (None: fitted per mode).
    band_factor : float, optional
        Regression band width in units of the pass-band rule's (default 2: the shape's
        ends on a clean record). ``<= 1``: the setting for a noisy sensor, which halves
        the noise taken in and also narrows a contact-signal band where the contact
        transfer would more than double the noise (at some cost at the ends).
    start_shapes : sequence of callable, optional
        Force-model methods: an extra starting shape per mode, ``x_m -> shape`` (e.g. the
        modes of an FE model of the bridge); the fit with the smallest misfit is kept.

    Returns
    -------
    ModeShapes

    Raises
    ------
    ConfigError
        For an unknown method, a bad vehicle or frequencies that are not positive.
    EstimatorError
        For a passage whose bridge part cannot be estimated.

    """
    spec = shapes.get(method)
    check_passage(passage)
    # the body-signal methods (paper and its corrections) do not use the vehicle
    v = as_vehicle(vehicle) if spec.needs_vehicle or vehicle is not None else None
    pos = np.asarray(positions_m, dtype=np.float64)
    freqs = tuple(float(f) for f in frequencies_hz)
    if not freqs or any(not f > 0 for f in freqs):
        msg = f'frequencies_hz={frequencies_hz!r} must hold positive values'
        raise ConfigError(msg)
    modes = (tuple(mode_numbers) if mode_numbers is not None
             else tuple(range(1, len(freqs) + 1)))
    req = shapes.ShapeRequest(spec.name, passage, v, freqs, pos, modes, zeta, band_factor,
                              start_shapes, _baseline_runner(passage, freqs, pos))
    return shapes.run(spec, req)


def _baseline_runner(passage, freqs, positions, result=None) -> Callable:
    """``request.baseline`` of the shape methods: the paper's pipeline on ``passage``."""
    def baseline(accel_m_s2=None, *, max_hz=None):
        if accel_m_s2 is None:
            if result is not None:
                return result
            return paper_pipeline(passage, freqs, positions)[0]
        return paper_pipeline(passage, freqs, positions, accel_m_s2=accel_m_s2, auto=False,
                              max_hz=max_hz)[0]
    return baseline


def paper_pipeline(passage: Passage, frequencies_hz: Sequence[float], positions_m: ArrayLike, *,
                   accel_m_s2: Optional[np.ndarray] = None, auto: bool = True,
                   max_hz: Optional[float] = None) -> tuple:
    """
    Run the paper's method as a user gets it: ``estimate(passage, EstimatorConfig())``.

    Parameters
    ----------
    passage : Passage
        The passage (column 0 is the sensor's mass).
    frequencies_hz : sequence of float
        One mode per given frequency (``modes``), Hz.
    positions_m : array_like
        Chainages of the shape samples, m.
    accel_m_s2 : ndarray, optional
        Replaces the passage's samples (e.g. the contact acceleration, low-passed at
        ``max_hz``: then ``max_frequency_hz``, which also bounds the search for a vehicle
        line in the margins).
    auto : bool
        Automatic peak picking first; when that fails (no peak, or fewer modes than
        asked), or without ``auto``, search bands of +/- ``PAPER_FALLBACK_BAND`` around
        ``frequencies_hz`` (the same knowledge the other methods start from).
    max_hz : float, optional
        ``max_frequency_hz`` of the run, Hz.

    Returns
    -------
    (EstimationResult, str)
        The result and the picking, ``'auto'`` or ``'bands'``.

    """
    p = sensor_passage(passage, accel_m_s2=accel_m_s2)
    freqs = [float(f) for f in frequencies_hz]
    base = dict(bridge_length_m=float(p.bridge_length_m), modes=len(freqs))
    if max_hz is not None:
        base['max_frequency_hz'] = float(max_hz)
    if auto:
        try:
            res = estimate(p, EstimatorConfig(**base), positions_m=positions_m)
            if len(res.modes) == len(freqs):
                return res, 'auto'
        except IdentificationError:
            pass
    bands = []
    for f in freqs:
        bands += [f * (1.0 - PAPER_FALLBACK_BAND), f * (1.0 + PAPER_FALLBACK_BAND)]
    res = estimate(p, EstimatorConfig(search_bands_hz=tuple(bands), **base),
                   positions_m=positions_m)
    return res, 'bands'
