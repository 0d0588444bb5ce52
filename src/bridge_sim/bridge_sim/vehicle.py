"""
Vehicles: the paper's sprung mass and a train of sprung masses at fixed spacings.

Each sprung mass (an axle) is a point mass on a linear spring and optional viscous
damper whose lower end (the massless wheel) follows the contact point: road elevation
plus bridge displacement under the wheel. The test vehicle is a :class:`VehicleTrain`;
its first sprung mass carries the sensor, the others (towed trailers) follow at
``offsets_m`` behind it.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from bridge_sim.errors import check_keys, check_number, ConfigError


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


@dataclass(frozen=True)
class VehicleTrain:
    """
    Sprung masses travelling together; ``offsets_m[i]`` is axle i's distance behind axle 0.

    ``offsets_m`` starts at 0 and does not decrease. A single sprung mass is
    ``VehicleTrain((SprungMass(...),), (0.0,))`` (see :meth:`single`).
    """

    axles: tuple
    offsets_m: tuple = (0.0,)

    def __post_init__(self):
        axles = tuple(a if isinstance(a, SprungMass) else SprungMass.from_dict(a)
                      for a in self.axles)
        offsets = tuple(check_number(f'vehicle.offsets_m[{i}]', v, low=0.0)
                        for i, v in enumerate(self.offsets_m))
        if not axles:
            msg = 'vehicle.axles is empty; give at least one sprung mass'
            raise ConfigError(msg)
        if len(offsets) != len(axles):
            msg = (f'vehicle.offsets_m={list(offsets)!r} must have one entry per axle '
                   f'({len(axles)} axles)')
            raise ConfigError(msg)
        if offsets[0] != 0.0 or any(b < a for a, b in zip(offsets, offsets[1:])):
            msg = f'vehicle.offsets_m={list(offsets)!r} must start at 0 and not decrease'
            raise ConfigError(msg)
        object.__setattr__(self, 'axles', axles)
        object.__setattr__(self, 'offsets_m', offsets)

    @classmethod
    def single(cls, mass_kg, stiffness_n_m, damping_n_s_m=0.0):
        """Return a one-axle train (the paper's test vehicle)."""
        return cls((SprungMass(mass_kg, stiffness_n_m, damping_n_s_m),), (0.0,))

    @property
    def n_axles(self):
        """Return the number of sprung masses."""
        return len(self.axles)

    @property
    def length_m(self):
        """Return the distance from the first to the last axle (m)."""
        return self.offsets_m[-1]

    @classmethod
    def from_dict(cls, d):
        """
        Build from ``{'axles': [{mass_kg, stiffness_n_m, damping_n_s_m}, ...], 'offsets_m'}``.

        A mapping with the keys of :class:`SprungMass` is accepted as a single axle.
        """
        if isinstance(d, dict) and 'mass_kg' in d:
            return cls((SprungMass.from_dict(d),), (0.0,))
        check_keys('vehicle', d, ('axles', 'offsets_m'), ('axles',))
        if not isinstance(d['axles'], (list, tuple)):
            msg = f'vehicle.axles={d["axles"]!r} must be a list of sprung masses'
            raise ConfigError(msg)
        axles = tuple(SprungMass.from_dict(a) for a in d['axles'])
        offsets = d.get('offsets_m', [0.0] if len(axles) == 1 else None)
        if not isinstance(offsets, (list, tuple)):
            msg = f'vehicle.offsets_m={offsets!r} must be a list with one entry per axle'
            raise ConfigError(msg)
        return cls(axles, tuple(offsets))

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'axles': [a.to_dict() for a in self.axles], 'offsets_m': list(self.offsets_m)}
