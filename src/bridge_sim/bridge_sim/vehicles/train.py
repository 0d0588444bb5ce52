"""
Sprung-mass train: sprung masses travelling together at fixed spacings.

The paper's test vehicle is a one-axle train; its first sprung mass carries the sensor
and the others (towed trailers) follow at ``offsets_m`` behind it. Scenario YAML:
``vehicle: {axles: [{mass_kg, stiffness_n_m, damping_n_s_m}, ...], offsets_m: [...]}``,
or the keys of one sprung mass (``model: sprung_mass`` or no ``model`` key), with an
optional ``accelerometers`` list (``{name, on: body, axle: i}``: on sprung mass i).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridge_sim.errors import check_keys, check_number, ConfigError
from bridge_sim.vehicles.base import (parse_accelerometers, register, SensorSpec,
                                      VehicleModel)
from bridge_sim.vehicles.sprung_mass import sprung_mass_matrices, SprungMass


@register('train', 'sprung_mass')
@dataclass(frozen=True)
class VehicleTrain(VehicleModel):
    """
    Sprung masses travelling together; ``offsets_m[i]`` is axle i's distance behind axle 0.

    ``offsets_m`` starts at 0 and does not decrease. A single sprung mass is
    ``VehicleTrain((SprungMass(...),), (0.0,))`` (see :meth:`single`). Without
    ``accelerometers`` the one sensor (name '') sits on the first sprung mass.
    """

    axles: tuple
    offsets_m: tuple = (0.0,)
    accelerometers: tuple = ()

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
        acc = parse_accelerometers(list(self.accelerometers), len(axles))
        for a in acc:
            if a.on != 'body':
                msg = (f'vehicle.accelerometers[{a.name}].on={a.on!r}: a sprung mass has '
                       'no axle mass; use on: body with axle: i')
                raise ConfigError(msg)
        object.__setattr__(self, 'axles', axles)
        object.__setattr__(self, 'offsets_m', offsets)
        object.__setattr__(self, 'accelerometers', acc)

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

    def matrices(self):
        """Return the train's :class:`~bridge_sim.vehicles.base.VehicleMatrices`."""
        return sprung_mass_matrices([a.mass_kg for a in self.axles],
                                    [a.stiffness_n_m for a in self.axles],
                                    [a.damping_n_s_m for a in self.axles], self.offsets_m)

    def sensors(self):
        """Return the accelerometers (default: one, name '', on the first sprung mass)."""
        n = self.n_axles
        specs = self.accelerometers or (None,)
        out = []
        for a in specs:
            i = 0 if a is None else a.axle
            row = np.zeros(n)
            row[i] = 1.0
            out.append(SensorSpec('' if a is None else a.name, 'body',
                                  float(self.offsets_m[i]), row))
        return tuple(out)

    @classmethod
    def from_dict(cls, d):
        """
        Build from ``{'axles': [{mass_kg, stiffness_n_m, damping_n_s_m}, ...], 'offsets_m'}``.

        A mapping with the keys of :class:`SprungMass` is accepted as a single axle;
        ``accelerometers`` is optional in both forms.
        """
        if isinstance(d, dict) and 'mass_kg' in d:
            d = dict(d)
            acc = d.pop('accelerometers', ())
            return cls((SprungMass.from_dict(d),), (0.0,), tuple(acc or ()))
        check_keys('vehicle', d, ('axles', 'offsets_m', 'accelerometers'), ('axles',))
        if not isinstance(d['axles'], (list, tuple)):
            msg = f'vehicle.axles={d["axles"]!r} must be a list of sprung masses'
            raise ConfigError(msg)
        axles = tuple(SprungMass.from_dict(a) for a in d['axles'])
        offsets = d.get('offsets_m', [0.0] if len(axles) == 1 else None)
        if not isinstance(offsets, (list, tuple)):
            msg = f'vehicle.offsets_m={offsets!r} must be a list with one entry per axle'
            raise ConfigError(msg)
        return cls(axles, tuple(offsets), tuple(d.get('accelerometers') or ()))

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        out = {'axles': [a.to_dict() for a in self.axles], 'offsets_m': list(self.offsets_m)}
        if self.accelerometers:
            out['accelerometers'] = [a.to_dict() for a in self.accelerometers]
        return out
