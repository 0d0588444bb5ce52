"""
Rigid two-axle vehicle: body heave and pitch, unsprung axle masses, suspension and tyres.

DOFs (from static equilibrium on a smooth rigid road, positive up): body heave ``z`` at
the centre of gravity, body pitch ``theta`` (rad, positive nose up, so the body point at
``x`` ahead of the centre of gravity moves ``z + x theta``), then each axle's vertical
displacement ``y_i``. Axle i sits at ``position_m`` ``a_i`` (+ towards the front, front
axle first); its suspension spring and damper act on ``z + a_i theta - y_i``, its tyre
spring and damper on ``y_i`` minus the road/deck under it (point contact, never losing
contact). The matrices are those of the quarter-car model extended to pitch (e.g.
Gillespie, *Fundamentals of Vehicle Dynamics*, 1992, ch. 5; Cebon, *Handbook of Vehicle-
Road Interaction*, 1999, ch. 4); more than two axles are accepted (the static loads
then follow from the springs). Scenario YAML: ``vehicle: {model: two_axle, body_mass_kg,
pitch_inertia_kg_m2, axles: [{position_m, mass_kg, suspension_stiffness_n_m,
suspension_damping_n_s_m, tyre_stiffness_n_m, tyre_damping_n_s_m}, ...],
accelerometers: [{name, on: body, position_m} | {name, on: axle, axle}, ...]}``. Without
``accelerometers`` the one sensor (name '') sits on the body above the front axle.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridge_sim.errors import check_keys, check_number, ConfigError
from bridge_sim.vehicles.base import (AccelerometerSpec, parse_accelerometers, register,
                                      SensorSpec, static_loads_per_g, VehicleMatrices,
                                      VehicleModel)

_AXLE_KEYS = ('position_m', 'mass_kg', 'suspension_stiffness_n_m',
              'suspension_damping_n_s_m', 'tyre_stiffness_n_m', 'tyre_damping_n_s_m')


@dataclass(frozen=True)
class Axle:
    """One axle: position from the centre of gravity (m, + front), unsprung mass, springs."""

    position_m: float
    mass_kg: float
    suspension_stiffness_n_m: float
    tyre_stiffness_n_m: float
    suspension_damping_n_s_m: float = 0.0
    tyre_damping_n_s_m: float = 0.0

    def __post_init__(self):
        for key in _AXLE_KEYS:
            rng = {'position_m': dict(low=-100.0, high=100.0),
                   'suspension_damping_n_s_m': dict(low=0.0),
                   'tyre_damping_n_s_m': dict(low=0.0)}.get(key, dict(low=0.0, low_open=True))
            object.__setattr__(self, key, check_number(f'vehicle.axles[].{key}',
                                                       getattr(self, key), **rng))

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with the field names as keys (dampers optional)."""
        check_keys('vehicle.axles[]', d, _AXLE_KEYS, ('position_m', 'mass_kg',
                                                      'suspension_stiffness_n_m',
                                                      'tyre_stiffness_n_m'))
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {key: getattr(self, key) for key in _AXLE_KEYS}


@register('two_axle')
@dataclass(frozen=True)
class TwoAxleVehicle(VehicleModel):
    """A rigid body on two (or more) axles; see the module docstring for the model."""

    body_mass_kg: float
    pitch_inertia_kg_m2: float
    axles: tuple
    accelerometers: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, 'body_mass_kg', check_number(
            'vehicle.body_mass_kg', self.body_mass_kg, low=0.0, low_open=True))
        object.__setattr__(self, 'pitch_inertia_kg_m2', check_number(
            'vehicle.pitch_inertia_kg_m2', self.pitch_inertia_kg_m2, low=0.0, low_open=True))
        if not isinstance(self.axles, (list, tuple)) or len(self.axles) < 2:
            msg = f'vehicle.axles={self.axles!r} must be a list of at least two axles'
            raise ConfigError(msg)
        axles = tuple(a if isinstance(a, Axle) else Axle.from_dict(a) for a in self.axles)
        pos = [a.position_m for a in axles]
        if any(b >= a for a, b in zip(pos, pos[1:])):
            msg = (f'vehicle.axles position_m={pos!r} must decrease strictly (front axle '
                   'first, + towards the front)')
            raise ConfigError(msg)
        object.__setattr__(self, 'axles', axles)
        object.__setattr__(self, 'accelerometers',
                           parse_accelerometers(list(self.accelerometers), len(axles)))

    @property
    def n_axles(self):
        """Return the number of axles."""
        return len(self.axles)

    @property
    def wheelbase_m(self):
        """Return the distance from the front to the rear axle (m)."""
        return self.axles[0].position_m - self.axles[-1].position_m

    @property
    def length_m(self):
        """Return the distance from the front to the rear contact (m)."""
        return self.wheelbase_m

    @property
    def total_mass_kg(self):
        """Return body plus axle masses (kg)."""
        return self.body_mass_kg + sum(a.mass_kg for a in self.axles)

    def matrices(self) -> VehicleMatrices:
        """Return the :class:`~bridge_sim.vehicles.base.VehicleMatrices` (z, theta, y_i)."""
        na = self.n_axles
        n = 2 + na
        mass = np.diag([self.body_mass_kg, self.pitch_inertia_kg_m2]
                       + [a.mass_kg for a in self.axles])
        stiff = np.zeros((n, n))
        damp = np.zeros((n, n))
        for i, a in enumerate(self.axles):
            b = np.zeros(n)
            b[0], b[1], b[2 + i] = 1.0, a.position_m, -1.0
            stiff += a.suspension_stiffness_n_m * np.outer(b, b)
            damp += a.suspension_damping_n_s_m * np.outer(b, b)
        dof = np.arange(2, n, dtype=np.int64)
        kt = np.array([a.tyre_stiffness_n_m for a in self.axles])
        ct = np.array([a.tyre_damping_n_s_m for a in self.axles])
        offsets = np.array([self.axles[0].position_m - a.position_m for a in self.axles])
        vertical = np.ones(n)
        vertical[1] = 0.0
        loads = static_loads_per_g(mass, stiff, dof, kt, vertical)
        return VehicleMatrices(mass, damp, stiff, dof, kt, ct, offsets, loads)

    def sensors(self) -> tuple:
        """Return the accelerometers (default: one, name '', on the body above axle 0)."""
        n = 2 + self.n_axles
        front = self.axles[0].position_m
        specs = self.accelerometers or (AccelerometerSpec('', 'body', front),)
        out = []
        for a in specs:
            row = np.zeros(n)
            if a.on == 'axle':
                row[2 + a.axle] = 1.0
                offset = front - self.axles[a.axle].position_m
            else:
                row[0], row[1] = 1.0, a.position_m
                offset = front - a.position_m
            out.append(SensorSpec(a.name, a.on, float(offset), row))
        return tuple(out)

    @classmethod
    def from_dict(cls, d):
        """Build from the scenario mapping (without its ``model`` key)."""
        check_keys('vehicle', d, ('body_mass_kg', 'pitch_inertia_kg_m2', 'axles',
                                  'accelerometers'),
                   ('body_mass_kg', 'pitch_inertia_kg_m2', 'axles'))
        if not isinstance(d['axles'], (list, tuple)):
            msg = f'vehicle.axles={d["axles"]!r} must be a list of axles'
            raise ConfigError(msg)
        return cls(d['body_mass_kg'], d['pitch_inertia_kg_m2'], tuple(d['axles']),
                   tuple(d.get('accelerometers') or ()))

    def to_dict(self):
        """Return a plain mapping (YAML-safe) with ``model: two_axle``."""
        out = {'model': 'two_axle', 'body_mass_kg': self.body_mass_kg,
               'pitch_inertia_kg_m2': self.pitch_inertia_kg_m2,
               'axles': [a.to_dict() for a in self.axles]}
        if self.accelerometers:
            out['accelerometers'] = [a.to_dict() for a in self.accelerometers]
        return out
