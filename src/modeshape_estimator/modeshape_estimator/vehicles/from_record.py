"""
A recorded drive of a two-axle vehicle: its accelerometer streams to a passage's estimate.

``replay`` cuts each crossing from one accelerometer stream (the main one) and the
odometry, as for any vehicle; for a two-axle vehicle whose every accelerometer was recorded
(``/vehicle/NAME/imu``, names, mounts and positions from the vehicle's ``accelerometers``),
this module builds the :class:`~.two_axle.WheelStreams` of that crossing and replaces the
single-sensor result by the model-based estimate of :func:`~.two_axle.estimate_two_axle`
(``method='model'``):

* clock: the passage's (uniform, IMU delay removed); every stream is interpolated onto it
  (linearly: the streams of one vehicle share their stamps, so this is a copy when they do);
* vertical: each three-axis stream is projected on its own measured gravity direction
  (:func:`~modeshape_estimator.passage.checks.vertical_from_gravity`, as the passage code
  does for the main stream), then gravity (the scenario's, 9.81 m/s^2 without one) is
  subtracted;
* body: a vehicle with accelerometers on both axles and none on the body gets the body above
  each axle from the axles through the suspensions (:func:`~.contact.body_from_axles`);
* chainage: the odometry's, interpolated by the passage and smoothed (its reports' noise
  would enter every mode's band, :mod:`.chainage`), is the front wheel's; the rear
  wheel is a wheelbase behind it. A reverse crossing (chainage falling) is estimated in its
  travel chainage ``L - x`` and its shapes are reported in bridge chainage, each mode's sign
  that of the forward estimate (positive on ``sin(n pi x / L)``).

The fit starts from the paper's pipeline run on a wheel's contact acceleration
(:func:`start_result`: the coupled frequencies, mode numbers, grid and reference shapes),
its frequencies found with no search bands unless the configuration gives them
(:func:`~.identify.auto_frequencies`: the vehicle's own modes kept out, the road cancelled
when the data show one).
Each mode's ``frequency_hz`` is then the loaded frequency (what the contact signal's
spectrum shows), ``unloaded_frequency_hz`` the fitted bridge alone, ``shape`` the fitted
shape, ``envelope`` its ``|psi|`` (kg^-1/2), ``band_hz`` the fitted band, MACs against the
reference, ``trusted`` / ``trust`` the mode's trust (:func:`model_fit_checked`: the
accelerometers' timing against the odometry checked and an offset found corrected by
refitting, :mod:`.timing`; each mode's SNR in its lobe and the agreement of two
independent estimates of its shape against limits derived from the target MAC,
:mod:`.fit_trust`; the fit's condition and frequency error; clipped streams); the spectral
fields (peak, amplitude, half-energy ratio, support level) stay those of the start.
No rclpy here, and no bridge_sim: the vehicle is the model object given.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Mapping, NamedTuple, Optional, Sequence

import numpy as np

from driveby_common.bag.topics import accelerometer_topic

from ..identification import merge_distance_hz
from ..passage import Passage
from ..passage.checks import saturated_run, vertical_from_gravity
from ..errors import EstimatorError, PassageError
from ..passage.record import Direction, NS
from ..reference import mac, paper_mac
from ..pipeline import BASELINE_METHOD, estimate
from ..result import EstimationResult
from .bumps import lowest_mode_hz, without_bumps
from .chainage import smooth_chainage
from .contact import as_two_axle, body_from_axles
from .identify import auto_frequencies, road_cancelled
from .fit_trust import FIT_TRUST, fit_trust, mode_checks, top_snr_db
from .timing import corrected_estimate, INFORMATIVE_RESIDUAL, timing_offset
from .two_axle import contact_passage, estimate_two_axle, WheelStreams

__all__ = ['CheckedFit', 'FALLBACK', 'FIT_TRUST', 'MODEL_NOTE', 'model_fit_checked',
           'model_result', 'passage_estimate', 'record_timing', 'saturated_streams',
           'SensorTopic', 'start_result', 'two_axle_sensors', 'TwoAxleSetup', 'wheel_streams']


FALLBACK = 'single-sensor estimate'
"""How :func:`passage_estimate` ends the warning of its fall-back."""
MODEL_NOTE = 'two-axle model-based estimate'
"""How :func:`model_result` starts the warning naming its estimate."""


class SensorTopic(NamedTuple):
    """One accelerometer of the vehicle and its topic."""

    name: str
    topic: str
    mount: str                      # 'body' or 'axle'
    position_m: Optional[float]     # body: ahead of the centre of gravity, m
    axle: Optional[int]             # axle: its index (0 front)


class TwoAxleSetup(NamedTuple):
    """A two-axle vehicle model and the topics of its accelerometers."""

    vehicle: Any
    sensors: tuple                  # of SensorTopic
    gravity_m_s2: float

    @property
    def topics(self) -> tuple:
        """Topics of every accelerometer, in the vehicle's order."""
        return tuple(s.topic for s in self.sensors)

    def missing(self, streams: Mapping[str, Any]) -> tuple:
        """Return the topics of ``streams`` (a record's ``imu_streams``) that are absent."""
        return tuple(t for t in self.topics if t not in streams)


def two_axle_sensors(vehicle: Any, *, gravity_m_s2: float = 9.81) -> Optional[TwoAxleSetup]:
    """
    Return the setup of a two-axle vehicle model, or None for another vehicle.

    Parameters
    ----------
    vehicle : VehicleModel-like
        A ``bridge_sim`` vehicle (``model_name``, ``axles``, ``accelerometers``).
    gravity_m_s2 : float
        Gravity of the drive, m/s^2 (subtracted from the vertical specific force).

    Returns
    -------
    TwoAxleSetup or None
        None unless the model is ``two_axle`` with two axles and named accelerometers
        (without them the vehicle has the single sensor of any vehicle).

    """
    if getattr(vehicle, 'model_name', None) != 'two_axle':
        return None
    specs = tuple(getattr(vehicle, 'accelerometers', ()) or ())
    if len(getattr(vehicle, 'axles', ())) != 2 or not specs:
        return None
    sensors = tuple(SensorTopic(s.name, accelerometer_topic(s.name), s.on,
                                float(s.position_m) if s.on == 'body' else None,
                                int(s.axle) if s.on == 'axle' else None) for s in specs)
    return TwoAxleSetup(vehicle, sensors, float(gravity_m_s2))


def _vertical_on(stream: Any, t_ns: np.ndarray, delay_ns: int, g: float,
                 max_gap_s: float) -> np.ndarray:
    """
    Vertical acceleration (gravity removed) of one ImuStream at the stamps ``t_ns``.

    Only the stream's samples over the passage (and one each side, for the interpolation)
    are read: a recording's other passages, and what is wrong in them (a NaN), do not
    enter this one. The gravity direction is measured over the same samples.
    """
    t = (np.asarray(stream.t_ns, dtype=np.int64) - delay_ns).astype(np.float64)
    keep = (t >= t_ns[0]) & (t <= t_ns[-1])
    f = np.asarray(stream.f_m_s2, dtype=np.float64)
    before, after = np.flatnonzero(t < t_ns[0]), np.flatnonzero(t > t_ns[-1])
    # the nearest sample beyond each end, where it is finite and near enough to interpolate
    for near in ([before[np.argmax(t[before])]] if before.size else []) + (
            [after[np.argmin(t[after])]] if after.size else []):
        edge = t_ns[0] if t[near] < t_ns[0] else t_ns[-1]
        if abs(t[near] - edge) <= max_gap_s * NS and np.all(np.isfinite(f[near])):
            keep[near] = True
    t, f = t[keep], f[keep]
    span = np.flatnonzero((t >= t_ns[0]) & (t <= t_ns[-1]))
    edges = np.r_[t_ns[0], t[span], t_ns[-1]]
    gap_s = float(np.max(np.diff(edges))) / NS
    if gap_s > max_gap_s:
        msg = (f'{stream.topic} leaves {gap_s:.3g} s of the passage without samples '
               f'(at most max_gap_s={max_gap_s:g} s)')
        raise PassageError(msg)
    bad = int(np.count_nonzero(~np.isfinite(f).reshape(f.shape[0], -1).all(axis=1)))
    if bad:
        msg = (f'{stream.topic} holds {bad} non-finite sample(s) during the passage '
               '(finite values needed)')
        raise PassageError(msg)
    up = vertical_from_gravity(f).values if f.ndim == 2 else f
    return np.interp(t_ns, t, up) - g


def wheel_streams(passage: Passage, streams: Mapping[str, Any], setup: TwoAxleSetup, *,
                  imu_delay_s: float = 0.0, max_gap_s: float = 0.5) -> WheelStreams:
    """
    Return the :class:`WheelStreams` of one passage (module notes), in travel chainage.

    A reverse crossing (chainage falling) is given in the travel chainage ``L - x``, so
    that both wheels run from 0 to ``L`` and the rear wheel trails the front one by the
    wheelbase either way; its shapes are mapped back to bridge chainage by
    :func:`model_result`.

    Parameters
    ----------
    passage : Passage
        A complete crossing cut from the main stream and the odometry.
    streams : mapping of str to ImuStream
        The record's ``imu_streams`` (every topic of ``setup`` present).
    setup : TwoAxleSetup
        The vehicle and its accelerometers.
    imu_delay_s : float
        Delay of the data behind its stamps, s (the passage cutter's ``imu_delay_s``).
    max_gap_s : float
        Longest stretch of the passage a stream may leave without samples, s (the
        cutter's ``max_gap_s``).

    Returns
    -------
    WheelStreams

    Raises
    ------
    KeyError
        If a topic of ``setup`` is not in ``streams`` (check :meth:`TwoAxleSetup.missing`).
    PassageError
        If a stream leaves more than ``max_gap_s`` of the passage without samples, holds
        non-finite values during the passage or measures no gravity.

    """
    n = passage.accel_m_s2.shape[0]
    t_ns = passage.t0_ns + np.arange(n) * (NS / passage.fs_hz)
    delay_ns = int(round(imu_delay_s * NS))
    g = setup.gravity_m_s2
    body, pos, axle = [], [], {}
    for s in setup.sensors:
        acc = _vertical_on(streams[s.topic], t_ns, delay_ns, g, max_gap_s)
        if s.mount == 'body':
            body.append(acc)
            pos.append(s.position_m)
        else:
            axle[s.axle] = acc
    v = as_two_axle(setup.vehicle)
    axles = np.stack([axle[0], axle[1]], axis=1) if sorted(axle) == [0, 1] else None
    if not body:
        if axles is None:
            msg = ('a two-axle estimate needs a body accelerometer or one on each axle; the '
                   f'vehicle has {", ".join(s.name for s in setup.sensors)}')
            raise PassageError(msg)
        # no body accelerometer: the body above each axle from the axles (its balance)
        body = list(body_from_axles(axles, passage.fs_hz, v).T)
        pos = [a.position_m for a in v.axles]
    front = smooth_chainage(passage.chainage_m, passage.fs_hz)
    if passage.direction == Direction.REVERSE:
        front = float(passage.bridge_length_m) - front
    wheelbase = v.axles[0].position_m - v.axles[1].position_m
    return WheelStreams(float(passage.fs_hz),
                        np.stack(body, axis=1), tuple(pos), axles,
                        np.stack([front, front - wheelbase], axis=1),
                        np.asarray(passage.speed_m_s, dtype=np.float64),
                        float(passage.bridge_length_m))


def saturated_streams(streams: WheelStreams) -> tuple:
    """
    Return the accelerometers of ``streams`` that clipped, as names ('body 0', 'axle 1').

    :func:`~modeshape_estimator.passage.checks.saturated_run` on each stream: a clipped
    sensor (its range exceeded, e.g. an axle over a joint) falsifies the wheel forces and
    the contact accelerations.
    """
    cols = [('body', k, a) for k, a in enumerate(np.asarray(streams.body_accel_m_s2).T)]
    if streams.axle_accel_m_s2 is not None:
        cols += [('axle', k, a) for k, a in enumerate(np.asarray(streams.axle_accel_m_s2).T)]
    return tuple(f'{mount} {k}' for mount, k, a in cols if saturated_run(a) is not None)


def record_timing(est: Any, streams: WheelStreams, vehicle: Any, positions_m: Any,
                  **fit_options: Any) -> Any:
    """
    Return the timing check of a model-based estimate, or None where it says nothing.

    :func:`~.timing.timing_offset` from the estimate's loaded frequencies (``fit_options``
    as the fit was made: ``gravity_m_s2``, ``cancel_road``, ``search``), marked by the top
    mode's residual; None when that residual is not below
    :data:`~.timing.INFORMATIVE_RESIDUAL` (the model explains less than half of the band's
    energy: the residual's least then does not mark the timing). A road-cancelled fit, whose
    band the road's residue fills, is marked by the top mode's lobe SNR instead
    (:func:`~.fit_trust.top_snr_db`, highest at the right timing).
    """
    if fit_options.get('cancel_road'):
        opts = {k: fit_options[k] for k in ('gravity_m_s2', 'cancel_road') if k in fit_options}

        def score(fitted, moved):
            return -top_snr_db(moved, vehicle, fitted, **opts)
        return timing_offset(streams, vehicle, est.frequencies_hz, positions_m, score=score,
                             **fit_options)
    top = est.fits[-1].residual
    if not top < INFORMATIVE_RESIDUAL:
        return None
    return timing_offset(streams, vehicle, est.frequencies_hz, positions_m, residual=top,
                         **fit_options)


class CheckedFit(NamedTuple):
    """What :func:`model_fit_checked` returns."""

    estimate: Any           # TwoAxleEstimate (refitted at the timing found, if it was)
    streams: WheelStreams   # the streams it was fitted on
    timing: Any             # TimingCheck or None
    trust: tuple            # one trust mapping per mode (:func:`~.fit_trust.fit_trust`)


def model_fit_checked(est: Any, streams: WheelStreams, vehicle: Any, positions_m: Any, *,
                      gravity_m_s2: float = 9.81,
                      cancel_road: Optional[bool] = None) -> CheckedFit:
    """
    Return a model-based estimate with its timing corrected and every mode's trust.

    :func:`record_timing` checks the accelerometers' timing against the odometry; an offset
    found (more than half a sample, inside the walk) is corrected: the estimate refitted
    with the streams shifted by it (:func:`~.timing.corrected_estimate`). The trust of each
    mode (:func:`~.fit_trust.fit_trust`) is then judged on that fit: its independent shape
    estimates (:func:`~.fit_trust.mode_checks`), its condition and frequency error, the
    timing and the clipped streams (:func:`saturated_streams`).

    Parameters
    ----------
    est : TwoAxleEstimate
        The estimate (``method='model'``) of ``streams``.
    streams : WheelStreams
        Its accelerometers.
    vehicle : TwoAxleParams, mapping or TwoAxleVehicle-like
        The vehicle model.
    positions_m : array_like
        Chainages of the shapes, m.
    gravity_m_s2 : float
        Gravity of the static wheel loads, m/s^2.
    cancel_road : bool, optional
        Whether the fit cancelled the road (None: as its automatic identification found).

    Returns
    -------
    CheckedFit

    """
    if cancel_road is None:
        cancel_road = est.identification is not None and est.identification.source == 'residual'
    opts = dict(gravity_m_s2=gravity_m_s2, cancel_road=bool(cancel_road))
    timing = record_timing(est, streams, vehicle, positions_m, **opts)
    est, streams, timing = corrected_estimate(est, streams, vehicle, timing, positions_m,
                                              **opts)
    checks = mode_checks(streams, vehicle, est, positions_m, **opts)
    clipped = saturated_streams(streams)
    trust = tuple(fit_trust(f, c, timing, clipped) for f, c in zip(est.fits, checks))
    return CheckedFit(est, streams, timing, trust)


def model_result(baseline: EstimationResult, streams: WheelStreams, setup: TwoAxleSetup,
                 *, frequencies_hz: Optional[Sequence[float]] = None,
                 identify: str = 'front') -> EstimationResult:
    """
    Replace the modes of a single-sensor result by the two-axle model-based estimate.

    Parameters
    ----------
    baseline : EstimationResult
        The single-sensor estimate of the same passage (its frequencies start the fit, its
        grid, mode numbers and reference shapes are kept).
    streams : WheelStreams
        The passage's accelerometers (:func:`wheel_streams`).
    setup : TwoAxleSetup
        The vehicle and its accelerometers.
    frequencies_hz : sequence of float, optional
        Coarse frequencies, Hz, one per mode of ``baseline`` (default: its frequencies).
    identify : {'front', 'auto'}
        How the fit's loaded frequencies are found (:func:`~.two_axle.estimate_two_axle`):
        in search bands around ``frequencies_hz`` on the front wheel's contact signal, or
        with no bands (then the road, when the data show one, is cancelled in the fit).

    Returns
    -------
    EstimationResult
        Modes as in the module notes; a warning line names the estimate.

    Raises
    ------
    EstimatorError
        If the fit cannot be made (:func:`~.two_axle.estimate_two_axle`).

    """
    if not baseline.modes:
        return baseline
    given = (frequencies_hz if frequencies_hz is not None
             else [m.frequency_hz for m in baseline.modes])
    pos = np.asarray(baseline.modes[0].positions_m, dtype=np.float64)
    length = float(streams.bridge_length_m)
    reverse = baseline.passage.direction == Direction.REVERSE
    fit_pos = length - pos if reverse else pos
    est = estimate_two_axle(streams, setup.vehicle, frequencies_hz=given,
                            positions_m=fit_pos, method='model',
                            gravity_m_s2=setup.gravity_m_s2, identify=identify)
    checked = model_fit_checked(est, streams, setup.vehicle, fit_pos,
                                gravity_m_s2=setup.gravity_m_s2)
    est, timing = checked.estimate, checked.timing
    modes = []
    for k, m in enumerate(baseline.modes):
        fit = est.fits[k]
        shape = np.asarray(est.shapes.shapes[k], dtype=np.float64)
        if reverse and np.sum(shape * np.sin(m.mode * np.pi * pos / length)) < 0.0:
            shape = -shape          # the sign of the forward estimate, in bridge chainage
        trust = checked.trust[k]
        upd = dict(frequency_hz=float(fit.loaded_frequency_hz),
                   unloaded_frequency_hz=float(fit.frequency_hz),
                   frequency_shift_hz=float(fit.loaded_frequency_hz - fit.frequency_hz),
                   shape=tuple(float(v) for v in shape),
                   envelope=tuple(float(v) for v in est.shapes.amplitudes[k]),
                   band_hz=tuple(float(b) for b in fit.band_hz),
                   trusted=trust['trusted'], trust=trust)
        if m.reference_shape is not None:
            ref = np.asarray(m.reference_shape, dtype=np.float64)
            upd.update(mac=mac(shape, ref), paper_mac=paper_mac(shape, ref))
        modes.append(dataclasses.replace(m, **upd))
    note = (f'{MODEL_NOTE} from {len(setup.sensors)} accelerometers '
            f'({", ".join(setup.topics)}): frequency_hz loaded, unloaded_frequency_hz the '
            f'bridge alone, envelope |psi| in kg^-1/2')
    if timing is not None and timing.corrected:
        note += (f'; accelerometer timing corrected by {timing.offset_s * 1e3:.3g} ms against '
                 f'the odometry (set imu_delay_s={timing.offset_s:.4g})')
    return dataclasses.replace(baseline, modes=tuple(modes),
                               warnings=tuple(baseline.warnings) + (note,) + est.transients)


def _noted(result: EstimationResult, note: str) -> EstimationResult:
    return dataclasses.replace(result, warnings=tuple(result.warnings) + (note,))


def start_result(passage: Passage, streams: WheelStreams, setup: TwoAxleSetup, config: Any,
                 reference: Any) -> EstimationResult:
    """
    Return the paper's pipeline on the passage with a wheel's contact signal.

    The vehicle's own modes removed (:func:`~.two_axle.contact_passage`), the pipeline finds
    the coupled bridge frequencies that start the model fit. Without ``search_bands_hz`` in
    ``config`` they are found with no bands (:func:`~.identify.auto_frequencies`: the
    vehicle's modes from its model kept out, the road's presence read from the data, up to
    ``config.modes`` of them), and the pipeline runs on the signal they were found on (the
    front wheel's contact signal, or the front-minus-rear residual on a road) inside one
    lobe of each (``merge_distance_hz``); with bands, on the front wheel's contact signal in
    those. Road pulses (joints) are cut first (:mod:`.bumps`). Only its frequencies, the
    passage's summary, the grid and the reference shapes are kept, so the steps that
    concern its own shapes are off (``support_check``, ``amplitude_steps``: on the short
    margins of a crossing the support check rejects true bridge peaks of a contact signal).
    The vehicle's lowest mode on a rigid road (:func:`~.bumps.lowest_mode_hz`, unless the
    configuration gives a vehicle frequency) is kept out of the bridge peaks: the deck's
    forced response to the body's ringing (after a joint) peaks there. Its warnings are
    marked as those of this start.

    Parameters
    ----------
    passage : Passage
        The crossing cut from the main stream.
    streams : WheelStreams
        Its accelerometers (:func:`wheel_streams`).
    setup : TwoAxleSetup
        The vehicle and its accelerometers.
    config : EstimatorConfig
        Estimator parameters.
    reference : ReferenceModes or None
        Reference shapes for MAC.

    Returns
    -------
    EstimationResult

    Raises
    ------
    EstimatorError
        As :func:`~modeshape_estimator.pipeline.estimate`, or
        :class:`~modeshape_estimator.errors.IdentificationError` if no bridge peak is found.

    """
    lp = 0.4 * streams.fs_hz
    wheels, u, _ = without_bumps(*contact_passage(streams, setup.vehicle, lp), setup.vehicle,
                                 lp)
    cfg = dataclasses.replace(config, support_check=False, amplitude_steps=False,
                              method=BASELINE_METHOD, vehicle_frequency_hz=(
                                  config.vehicle_frequency_hz or lowest_mode_hz(setup.vehicle)))
    signal, where = u[:, 0], 'the front wheel\'s contact signal'
    notes = ()
    if config.search_bands is None:
        auto = auto_frequencies(u, wheels, setup.vehicle, config.modes,
                                max_hz=config.max_frequency_hz or None)
        duration = (wheels.exit_index - wheels.entry_index) / wheels.fs_hz
        merge = merge_distance_hz(auto.frequencies_hz.size, wheels.bridge_length_m / duration,
                                  wheels.bridge_length_m, 1.0 / duration)
        cfg = dataclasses.replace(cfg, modes=auto.frequencies_hz.size, search_bands_hz=tuple(
            x for f in auto.frequencies_hz for x in (f - merge, f + merge)))
        if auto.source == 'residual':
            signal, where = road_cancelled(u, wheels), 'the road-cancelled residual'
        notes = auto.warnings
    result = estimate(dataclasses.replace(passage, accel_m_s2=signal), cfg, reference)
    marked = tuple(f'start frequencies (paper pipeline on {where}): {w}'
                   for w in notes + tuple(result.warnings))
    return dataclasses.replace(result, warnings=marked)


def passage_estimate(passage: Passage, streams: Mapping[str, Any], setup: TwoAxleSetup,
                     config: Any, reference: Any) -> EstimationResult:
    """
    Return the two-axle estimate of a passage, or the single-sensor one with a warning.

    Parameters
    ----------
    passage : Passage
        The complete crossing cut from the main stream.
    streams : mapping of str to ImuStream
        The record's ``imu_streams``.
    setup : TwoAxleSetup
        The vehicle and its accelerometers.
    config : EstimatorConfig
        Estimator parameters (``passage.imu_delay_s`` shifts every stream as the main one).
    reference : ReferenceModes or None
        Reference shapes for MAC.

    Returns
    -------
    EstimationResult
        :func:`model_result` of :func:`start_result` (either direction, shapes in bridge
        chainage); the single-sensor estimate
        (:func:`~modeshape_estimator.pipeline.estimate`) with a warning when topics are
        missing or the two-axle estimate fails.

    Raises
    ------
    EstimatorError
        As :func:`~modeshape_estimator.pipeline.estimate`, when the fall-back is taken.

    """
    def single(note):
        return _noted(estimate(passage, config, reference), f'{note}: {FALLBACK}')

    missing = setup.missing(streams)
    if missing:
        return single(f'two-axle vehicle without the accelerometer topic(s) '
                      f'{", ".join(missing)} in the bag')
    try:
        ws = wheel_streams(passage, streams, setup, imu_delay_s=config.passage.imu_delay_s,
                           max_gap_s=config.passage.max_gap_s)
        return model_result(start_result(passage, ws, setup, config, reference), ws, setup,
                            identify='front' if config.search_bands else 'auto')
    except EstimatorError as exc:
        return single(f'two-axle estimate failed ({exc})')
