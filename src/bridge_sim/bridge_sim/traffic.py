"""Accompanying random traffic (the seed paper's Table 2).

Each accompanying vehicle is a sprung mass (default 1000 kg on 170 kN/m, undamped)
moving at its own constant speed. ``spacing_m`` is its chainage minus the chainage of
the test vehicle's first axle at the instant that axle enters the bridge (chainage 0):
positive ahead of the test vehicle, negative behind. Speeds not given are drawn
uniformly from ``speed_range_m_s`` (default 1-4 m/s) with a seeded
``numpy.random.Generator``. Vehicles enter and leave the bridge independently; off the
bridge they ride on the (possibly rough) road and do not load the deck.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridge_sim.errors import check_keys, check_number, ConfigError
from bridge_sim.vehicle import SprungMass

DEFAULT_SPEED_RANGE_M_S = (1.0, 4.0)


@dataclass(frozen=True)
class TrafficVehicleSpec:
    """One accompanying vehicle as configured; ``speed_m_s=None`` means drawn at random."""

    mass_kg: float = 1000.0
    stiffness_n_m: float = 170000.0
    damping_n_s_m: float = 0.0
    spacing_m: float = 0.0
    speed_m_s: float | None = None

    def __post_init__(self):
        SprungMass(self.mass_kg, self.stiffness_n_m, self.damping_n_s_m)
        object.__setattr__(self, 'spacing_m', check_number('traffic.spacing_m',
                                                           self.spacing_m))
        if self.speed_m_s is not None:
            object.__setattr__(self, 'speed_m_s', check_number(
                'traffic.speed_m_s', self.speed_m_s, low=0.0, low_open=True, high=100.0))

    @property
    def sprung_mass(self):
        """Return the vehicle as a :class:`SprungMass`."""
        return SprungMass(self.mass_kg, self.stiffness_n_m, self.damping_n_s_m)

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with the field names as keys."""
        check_keys('traffic.vehicles[]', d, ('mass_kg', 'stiffness_n_m', 'damping_n_s_m',
                                             'spacing_m', 'speed_m_s'), ('spacing_m',))
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'mass_kg': self.mass_kg, 'stiffness_n_m': self.stiffness_n_m,
                'damping_n_s_m': self.damping_n_s_m, 'spacing_m': self.spacing_m,
                'speed_m_s': self.speed_m_s}


#: The paper's Table 2: three vehicles of 1000 kg, 170 kN/m at 1, 3 and 5 m.
TABLE_2 = (TrafficVehicleSpec(spacing_m=1.0), TrafficVehicleSpec(spacing_m=3.0),
           TrafficVehicleSpec(spacing_m=5.0))


@dataclass(frozen=True)
class TrafficConfig:
    """Accompanying traffic of a scenario (off unless ``enabled``)."""

    enabled: bool = False
    vehicles: tuple = TABLE_2
    speed_range_m_s: tuple = DEFAULT_SPEED_RANGE_M_S

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            msg = f'traffic.enabled={self.enabled!r} must be true or false'
            raise ConfigError(msg)
        veh = tuple(v if isinstance(v, TrafficVehicleSpec) else TrafficVehicleSpec.from_dict(v)
                    for v in self.vehicles)
        object.__setattr__(self, 'vehicles', veh)
        rng = self.speed_range_m_s
        if not isinstance(rng, (list, tuple)) or len(rng) != 2:
            msg = f'traffic.speed_range_m_s={rng!r} must be a pair (low, high) in m/s'
            raise ConfigError(msg)
        lo = check_number('traffic.speed_range_m_s[0]', rng[0], low=0.0, low_open=True)
        hi = check_number('traffic.speed_range_m_s[1]', rng[1], low=lo, high=100.0)
        object.__setattr__(self, 'speed_range_m_s', (lo, hi))

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with keys ``enabled``, ``vehicles``, ``speed_range_m_s``."""
        if isinstance(d, bool):
            return cls(enabled=d)
        check_keys('traffic', d, ('enabled', 'vehicles', 'speed_range_m_s'))
        d = dict(d)
        if 'vehicles' in d:
            if not isinstance(d['vehicles'], (list, tuple)):
                msg = f'traffic.vehicles={d["vehicles"]!r} must be a list'
                raise ConfigError(msg)
            d['vehicles'] = tuple(TrafficVehicleSpec.from_dict(v) for v in d['vehicles'])
        if isinstance(d.get('speed_range_m_s'), list):
            d['speed_range_m_s'] = tuple(d['speed_range_m_s'])
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'enabled': self.enabled, 'vehicles': [v.to_dict() for v in self.vehicles],
                'speed_range_m_s': list(self.speed_range_m_s)}


@dataclass(frozen=True)
class TrafficVehicle:
    """A drawn accompanying vehicle: its sprung mass, constant speed and spacing."""

    vehicle: SprungMass
    speed_m_s: float
    spacing_m: float

    def chainage_m(self, t_s, t_entry_s):
        """Chainage (m) at times ``t_s``, given the test vehicle's bridge entry time."""
        return self.spacing_m + self.speed_m_s * (np.asarray(t_s, float) - t_entry_s)


def draw_traffic(config, rng):
    """Return the accompanying vehicles of ``config`` with speeds drawn from ``rng``.

    One uniform draw is taken per vehicle (also for vehicles with a fixed speed), so the
    draws of the others do not depend on which speeds are fixed. Returns ``()`` when
    traffic is disabled.
    """
    if not config.enabled:
        return ()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo, hi = config.speed_range_m_s
    draws = rng.uniform(lo, hi, len(config.vehicles))
    return tuple(TrafficVehicle(v.sprung_mass, float(d if v.speed_m_s is None else v.speed_m_s),
                                v.spacing_m) for v, d in zip(config.vehicles, draws))
