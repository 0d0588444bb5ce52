"""
Inputs of the shape methods: the sprung mass, and passages made from plain arrays.

Every method takes a :class:`~modeshape_estimator.passage.Passage`, the estimator's one
passage type. A passage for the two-mass methods carries (N, a) accelerations and
chainages (column 0: the sensor's mass, first on the bridge); :func:`passage_from_arrays`
builds one from arrays on a uniform clock (simulations, tests) and :func:`sensor_passage`
gives the single-column view the paper's pipeline reads.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple, Optional

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError, EstimatorError
from ..passage import Passage

__all__ = ['VehicleParams', 'as_vehicle', 'check_passage', 'passage_from_arrays',
           'sensor_passage']


class VehicleParams(NamedTuple):
    """Sprung mass of the instrumented vehicle (SI units)."""

    mass_kg: float
    stiffness_n_m: float
    damping_n_s_m: float = 0.0


def as_vehicle(vehicle: Any) -> VehicleParams:
    """
    Return :class:`VehicleParams` from a ``SprungMass``-like object, mapping or tuple.

    Raises
    ------
    ConfigError
        If the mass or the stiffness is not > 0 or the damping is negative.

    """
    if isinstance(vehicle, VehicleParams):
        v = vehicle
    elif isinstance(vehicle, dict):
        v = VehicleParams(float(vehicle['mass_kg']), float(vehicle['stiffness_n_m']),
                          float(vehicle.get('damping_n_s_m', 0.0)))
    elif hasattr(vehicle, 'mass_kg') and hasattr(vehicle, 'stiffness_n_m'):
        v = VehicleParams(float(vehicle.mass_kg), float(vehicle.stiffness_n_m),
                          float(getattr(vehicle, 'damping_n_s_m', 0.0)))
    else:
        v = VehicleParams(*(float(a) for a in vehicle))
    if not (v.mass_kg > 0 and v.stiffness_n_m > 0 and v.damping_n_s_m >= 0):
        msg = (f'vehicle mass_kg={v.mass_kg} and stiffness_n_m={v.stiffness_n_m} must be '
               f'> 0 and damping_n_s_m={v.damping_n_s_m} >= 0')
        raise ConfigError(msg)
    return v


def _column0(a: np.ndarray) -> np.ndarray:
    return a[:, 0] if a.ndim == 2 else a


def passage_from_arrays(fs_hz: float, accel_m_s2: ArrayLike, chainage_m: ArrayLike,
                        speed_m_s: ArrayLike, entry_index: int,
                        exit_index: int, bridge_length_m: float, *,
                        source: str = '') -> Passage:
    """
    Build a complete :class:`~modeshape_estimator.passage.Passage` from uniform arrays.

    Parameters
    ----------
    fs_hz : float
        Sample rate, Hz.
    accel_m_s2, chainage_m : array_like (N,) or (N, a)
        Acceleration (m/s^2; a constant offset is harmless) and chainage (m) of each sprung
        mass on one wheel path, column 0 first on the bridge.
    speed_m_s : array_like (N,)
        Speed, m/s.
    entry_index, exit_index : int
        ``accel_m_s2[entry_index:exit_index]`` is column 0's part between entry and exit.
    bridge_length_m : float
        Bridge length, m.
    source : str
        Where the arrays came from.

    Returns
    -------
    Passage
        Sample 0 at stamp 0; crossing stamps interpolated where column 0's chainage passes
        0 and the bridge length.

    """
    x0 = _column0(np.asarray(chainage_m, dtype=np.float64))
    fs = float(fs_hz)
    t_ns = np.arange(x0.size) * (1e9 / fs)
    xm = np.maximum.accumulate(x0) + np.arange(x0.size) * 1e-12
    length = float(bridge_length_m)
    cross = [int(round(float(np.interp(c, xm, t_ns)))) for c in (0.0, length)]
    return Passage(index=0, t0_ns=0, fs_hz=fs, accel_m_s2=accel_m_s2, chainage_m=chainage_m,
                   speed_m_s=np.asarray(speed_m_s, dtype=np.float64),
                   entry_index=int(entry_index), exit_index=int(exit_index),
                   entry_ns=cross[0], exit_ns=cross[1], bridge_length_m=length,
                   source=source)


def sensor_passage(passage: Passage, *, accel_m_s2: Optional[np.ndarray] = None) -> Passage:
    """
    Return the single-sensor passage the paper's pipeline reads.

    Column 0 of the chainage and of the samples (``accel_m_s2`` if given, e.g. a contact
    acceleration), the samples' mean removed.
    """
    acc = _column0(np.asarray(passage.accel_m_s2 if accel_m_s2 is None else accel_m_s2,
                              dtype=np.float64))
    x = _column0(np.asarray(passage.chainage_m, dtype=np.float64))
    return replace(passage, accel_m_s2=acc - np.mean(acc), chainage_m=x)


def check_passage(p: Passage) -> None:
    """
    Raise if ``p``'s bridge part or its rates cannot be estimated.

    Raises
    ------
    EstimatorError
        If the entry and exit indices do not leave >= 16 samples inside the record.
    ConfigError
        If the sample rate or the bridge length is not > 0.

    """
    n = np.asarray(p.accel_m_s2).shape[0]
    if not (0 <= p.entry_index < p.exit_index <= n) or p.exit_index - p.entry_index < 16:
        msg = (f'passage entry_index={p.entry_index}, exit_index={p.exit_index} must satisfy '
               f'0 <= entry < exit <= {n} with >= 16 samples between')
        raise EstimatorError(msg)
    if not (p.fs_hz > 0 and p.bridge_length_m > 0):
        msg = f'fs_hz={p.fs_hz} and bridge_length_m={p.bridge_length_m} must be > 0'
        raise ConfigError(msg)
