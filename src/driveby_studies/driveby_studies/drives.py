"""
Simulated drives for the studies: passages cut from ``bridge_sim`` runs, sensor noise, FE modes.

The studies score the estimator against the simulator's finite-element modes; this module
is the only place that turns a simulation record into the estimator's
:class:`~modeshape_estimator.passage.Passage` (arrays on the simulation clock, (N, a)
columns for a test vehicle of ``a`` sprung masses) and runs ``vehicle_sensor``'s
accelerometer on it (white noise alone, :func:`noisy_accel`; a preset on every stream of a
two-axle vehicle, :func:`preset_streams`; the whole drive through the sensor models and the
estimator's passage cutter, :func:`sensed_passage`).
"""
from typing import Any, Optional

from bridge_sim import simulate_cli
from bridge_sim.beam import BeamModel
from modeshape_estimator.errors import PartialPassageError
from modeshape_estimator.passage import extract_passages, Passage
from modeshape_estimator.shapes import passage_from_arrays
import numpy as np
from numpy.typing import ArrayLike
from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig
from vehicle_sensor.position import PositionConfig

__all__ = ['fe_modes', 'noisy_accel', 'preset_streams', 'sensed_passage',
           'simulated_passage']


def simulated_passage(sim: Any, *, accel_m_s2: Optional[np.ndarray] = None,
                      margin_s: Optional[float] = None) -> Passage:
    """
    Cut a passage from a ``bridge_sim`` ``SimulationResult``-like record.

    Parameters
    ----------
    sim : SimulationResult
        Uses ``time_s``, ``chainage_m`` (N, a), ``speed_m_s``, ``body_acc_m_s2`` (N, a) and
        ``scenario.bridge.length_m``.
    accel_m_s2 : ndarray, optional
        Replaces the body accelerations (e.g. a sensor model's output), (N,) or (N, a).
    margin_s : float, optional
        Keep this much before entry and after exit, s (None: the whole run).

    Returns
    -------
    Passage
        One column per sprung mass ((N,) for a single one), body accelerations as they
        are (no gravity), crossing of mass 0 at its chainages 0 and L.

    """
    t = np.asarray(sim.time_s, dtype=np.float64)
    x = np.asarray(sim.chainage_m, dtype=np.float64)
    acc = np.asarray(sim.body_acc_m_s2 if accel_m_s2 is None else accel_m_s2,
                     dtype=np.float64)
    length = float(sim.scenario.bridge.length_m)
    fs = 1.0 / float(np.median(np.diff(t)))
    x0 = x[:, 0] if x.ndim == 2 else x
    entry = int(np.searchsorted(x0, 0.0))
    exit_ = int(np.searchsorted(x0, length, side='right'))
    lo, hi = 0, t.size
    if margin_s is not None:
        m = int(round(margin_s * fs))
        lo, hi = max(0, entry - m), min(t.size, exit_ + m)
    if acc.ndim == 2 and acc.shape[1] == 1:
        acc, x = acc[:, 0], x[:, 0]
    elif x.ndim == 2 and acc.ndim == 1:
        x = x[:, 0]
    return passage_from_arrays(fs, acc[lo:hi], x[lo:hi], np.asarray(sim.speed_m_s)[lo:hi],
                               entry - lo, exit_ - lo, length, source='simulation')


def fe_modes(scenario: Any, n_modes: int, positions: ArrayLike) -> tuple:
    """
    Return (frequencies Hz, shapes (n_modes, P)) of the scenario's FE bridge model.

    Parameters
    ----------
    scenario : Scenario
        A ``bridge_sim`` scenario.
    n_modes : int
        Number of modes.
    positions : array_like
        Chainages of the shape samples, m.

    """
    modes = BeamModel(scenario.bridge).modes(n_modes)
    return modes.frequencies_hz, modes.shapes_at(positions).T


def noisy_accel(sim: Any, noise_ug_rthz: float, seed: int) -> np.ndarray:
    """
    Return the body accelerations seen through ``vehicle_sensor``'s accelerometer (noise only).

    White noise of ``noise_ug_rthz`` (micro-g per root hertz), no bias, scale error or
    quantisation, at the simulation's rate; one draw per ``seed`` and sprung mass.
    Returns (N, a) m/s^2, gravity removed.
    """
    fs = 1.0 / float(np.median(np.diff(sim.time_s)))
    cfg = AccelerometerConfig(noise_density_ug_rthz=float(noise_ug_rthz), bias_ug=0.0,
                              bias_walk_ug_rts=0.0, scale_factor_error=0.0, resolution_bits=0,
                              range_g=100.0, output_rate_hz=fs)
    out = []
    acc = np.atleast_2d(np.asarray(sim.body_acc_m_s2).T).T
    for j in range(acc.shape[1]):
        sensor = Accelerometer(cfg, input_rate_hz=fs, seed=int(seed) * 7919 + j)
        _, f = sensor.process(sim.t_ns, acc[:, j] + sim.gravity_m_s2)
        out.append(np.asarray(f) - sim.gravity_m_s2)
    return np.stack(out, axis=1)


def preset_streams(sim: Any, streams: Any, preset: str, *, delay_off: bool = True) -> Any:
    """
    Return a two-axle vehicle's streams seen through an accelerometer ``preset``.

    Every stream (body 0, 1, then axle 0, 1; seeds 0-3 in that order) through
    ``vehicle_sensor``'s model at the simulation's rate (the preset's output rate; a preset
    that decimates is refused), its anti-alias filter's group delay taken off the values
    unless ``delay_off`` is False (as the passage cutter does with ``imu_delay_s``: the
    values at their true times). ``streams``: ``WheelStreams`` of
    ``streams_from_simulation(sim)``.
    """
    cfg = AccelerometerConfig.preset(preset)
    g = float(sim.gravity_m_s2)
    t_ns = np.round(np.asarray(sim.time_s) * 1e9).astype(np.int64)
    t = t_ns * 1e-9

    def sensed(accel, seed):
        sensor = Accelerometer(cfg, input_rate_hz=streams.fs_hz, seed=seed)
        stamps, f = sensor.process(t_ns, accel + g)
        if not np.array_equal(stamps, t_ns):
            raise ValueError(f'preset {preset!r} does not sample at the simulation\'s rate')
        return np.interp(t, t - sensor.group_delay_s, f) - g if delay_off else f - g
    body = np.stack([sensed(a, k) for k, a in enumerate(streams.body_accel_m_s2.T)], axis=1)
    axle = np.stack([sensed(a, 2 + k) for k, a in enumerate(streams.axle_accel_m_s2.T)],
                    axis=1)
    return streams._replace(body_accel_m_s2=body, axle_accel_m_s2=axle)


def sensed_passage(scenario: Any, sensor: str = 'ideal') -> Passage:
    """
    Return the complete passage of one drive through the sensor models, as a user records it.

    ``bridge_sim``'s drive (``simulate_cli.simulate_drive``: the accelerometer ``sensor``, an
    ``AccelerometerConfig`` preset or ``'ideal'``, and the position sensor) cut by the
    estimator's :func:`~modeshape_estimator.passage.extract_passages`.

    Raises
    ------
    PartialPassageError
        When the drive holds no complete passage.

    """
    setup = (simulate_cli.load_sensor('ideal') if sensor == 'ideal' else
             simulate_cli.SensorSetup(AccelerometerConfig.preset(sensor), PositionConfig(), 0))
    drive = simulate_cli.simulate_drive(scenario, setup, passes=1)
    passages = extract_passages(drive.imu_t_ns, drive.imu_f_m_s2, drive.odom_t_ns,
                                drive.odom_x_m, drive.odom_v_m_s,
                                bridge_length_m=float(scenario.bridge.length_m))
    ok = [p for p in passages if p.ok]
    if not ok:
        msg = f'no complete passage in the drive ({[p.reason for p in passages]})'
        raise PartialPassageError(msg)
    return ok[0]
