"""
The paper's sprung mass: a point mass on a linear spring and optional viscous damper.

Its lower end (the massless wheel) follows the contact point: road elevation plus bridge
displacement under the wheel. It is the unit of the sprung-mass train
(:mod:`bridge_sim.vehicles.train`) and of the accompanying traffic.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from bridge_sim.errors import check_keys, check_number
from bridge_sim.vehicles.base import VehicleMatrices


@dataclass(frozen=True)
class SprungMass:
    """Sprung mass ``mass_kg`` on a spring ``stiffness_n_m`` and damper ``damping_n_s_m``."""

    mass_kg: float
    stiffness_n_m: float
    damping_n_s_m: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, 'mass_kg', check_number(
            'vehicle.mass_kg', self.mass_kg, low=0.0, low_open=True))
        object.__setattr__(self, 'stiffness_n_m', check_number(
            'vehicle.stiffness_n_m', self.stiffness_n_m, low=0.0, low_open=True))
        object.__setattr__(self, 'damping_n_s_m', check_number(
            'vehicle.damping_n_s_m', self.damping_n_s_m, low=0.0))

    @property
    def omega_rad_s(self):
        """Return the undamped circular frequency sqrt(k/m) (rad/s) on a rigid road."""
        return math.sqrt(self.stiffness_n_m / self.mass_kg)

    @property
    def frequency_hz(self):
        """Return the undamped natural frequency (Hz) on a rigid road."""
        return self.omega_rad_s / (2.0 * math.pi)

    @property
    def damping_ratio(self):
        """Return the damping ratio c / (2 sqrt(k m))."""
        return self.damping_n_s_m / (2.0 * math.sqrt(self.stiffness_n_m * self.mass_kg))

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with keys ``mass_kg``, ``stiffness_n_m``, ``damping_n_s_m``."""
        check_keys('vehicle', d, ('mass_kg', 'stiffness_n_m', 'damping_n_s_m'),
                   ('mass_kg', 'stiffness_n_m'))
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'mass_kg': self.mass_kg, 'stiffness_n_m': self.stiffness_n_m,
                'damping_n_s_m': self.damping_n_s_m}


def sprung_mass_matrices(mass_kg, stiffness_n_m, damping_n_s_m,
                         offsets_m=None) -> VehicleMatrices:
    """
    Return the matrices of independent sprung masses (one DOF and one contact each).

    Parameters
    ----------
    mass_kg, stiffness_n_m, damping_n_s_m : array_like (w,)
        Masses (kg, > 0), springs (N/m) and dampers (N s/m), >= 0. A zero spring and
        damper is a moving constant force ``m g``.
    offsets_m : array_like (w,), optional
        Distance of each behind the first (m); zeros by default.

    Returns
    -------
    VehicleMatrices
        Diagonal mass, zero own damping and stiffness; static loads ``m`` per unit g.

    """
    m = np.asarray(mass_kg, float).reshape(-1)
    w = m.size
    off = np.zeros(w) if offsets_m is None else np.asarray(offsets_m, float)
    return VehicleMatrices(np.diag(m), np.zeros((w, w)), np.zeros((w, w)),
                           np.arange(w, dtype=np.int64),
                           np.asarray(stiffness_n_m, float).reshape(-1),
                           np.asarray(damping_n_s_m, float).reshape(-1), off, m.copy())
