"""
Simulated drives for the studies: passages cut from ``bridge_sim`` runs, sensor noise, FE modes.

The studies score the estimator against the simulator's finite-element modes; this module
is the only place that turns a simulation record into the estimator's
:class:`~modeshape_estimator.passage.Passage` (arrays on the simulation clock, (N, a)
columns for a test vehicle of ``a`` sprung masses) and runs ``vehicle_sensor``'s
accelerometer on it.
"""
from typing import Any, Optional

from bridge_sim.beam import BeamModel
from modeshape_estimator.passage import Passage
from modeshape_estimator.shapes import passage_from_arrays
import numpy as np
from numpy.typing import ArrayLike
from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig

__all__ = ['fe_modes', 'noisy_accel', 'simulated_passage']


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
