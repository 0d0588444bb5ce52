"""
The vehicle-model interface that the coupled integrator drives, and the model registry.

A vehicle model is a linear system of its own: mass, damping and stiffness matrices over
its DOFs (measured from static equilibrium on a smooth rigid road, positive up), plus
contact springs and dampers (tyres) that tie one DOF each to the road/deck under a
contact point. The integrator needs nothing else, so a new vehicle is one new module
that subclasses :class:`VehicleModel` and registers its ``model:`` name (the scenario
YAML's ``vehicle.model`` key) with :func:`register`. Accelerometers are rows over the
DOFs (vertical acceleration at the sensor), see :class:`SensorSpec`.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from bridge_sim.errors import check_keys, check_number, ConfigError

_REGISTRY = {}


class VehicleMatrices(NamedTuple):
    """
    One vehicle as the integrator sees it (n DOFs, w contacts).

    Attributes
    ----------
    mass, damping, stiffness : numpy.ndarray (n, n)
        The vehicle's own matrices (kg, N s/m, N/m; rotations in rad), contact springs
        excluded.
    contact_dof : numpy.ndarray (w,) of int
        DOF that contact j's spring and damper attach to.
    contact_stiffness_n_m, contact_damping_n_s_m : numpy.ndarray (w,)
        Contact (tyre) spring and damper of each contact.
    contact_offset_m : numpy.ndarray (w,)
        Distance of each contact behind the front contact (m, first entry 0).
    static_load_per_g : numpy.ndarray (w,)
        Static force of each contact on a rigid road divided by gravity (kg).

    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    contact_dof: np.ndarray
    contact_stiffness_n_m: np.ndarray
    contact_damping_n_s_m: np.ndarray
    contact_offset_m: np.ndarray
    static_load_per_g: np.ndarray


class SensorSpec(NamedTuple):
    """
    One accelerometer of a vehicle model.

    ``name`` (topic part, '' for the single sensor), ``mount`` ('body' | 'axle'),
    ``offset_m`` (chainage behind the front contact, m) and ``row`` (n,) such that
    ``row @ qdd`` is its vertical acceleration (m/s^2).
    """

    name: str
    mount: str
    offset_m: float
    row: np.ndarray


class VehicleModel:
    """
    Base class of the test-vehicle models (frozen dataclasses in their own modules).

    Subclasses define :meth:`matrices`, :meth:`sensors`, :meth:`to_dict` and
    ``from_dict`` and are registered by name with :func:`register`.
    """

    model_name = ''

    def matrices(self) -> VehicleMatrices:
        """
        Return the vehicle's matrices and contacts.

        Returns
        -------
        VehicleMatrices

        """
        raise NotImplementedError

    def sensors(self) -> tuple:
        """
        Return the accelerometers, first the one that ``specific_force_m_s2`` reports.

        Returns
        -------
        tuple of SensorSpec

        """
        raise NotImplementedError

    @property
    def length_m(self) -> float:
        """Return the distance from the front to the rear contact (m)."""
        return float(self.matrices().contact_offset_m[-1])

    @property
    def n_contacts(self) -> int:
        """Return the number of road contacts."""
        return int(self.matrices().contact_dof.size)

    def frequencies_hz(self) -> np.ndarray:
        """
        Return the undamped natural frequencies on rigid ground (Hz, ascending).

        The generalised eigenproblem ``K_g phi = w^2 M phi`` with ``K_g`` the vehicle's
        stiffness plus its contact springs (the road held fixed).

        Returns
        -------
        numpy.ndarray (n,)

        """
        import scipy.linalg
        mats = self.matrices()
        w2 = scipy.linalg.eigh(ground_stiffness(mats), mats.mass, eigvals_only=True)
        return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi)


def ground_stiffness(mats: VehicleMatrices) -> np.ndarray:
    """
    Return the vehicle stiffness with its contact springs fixed to rigid ground.

    Parameters
    ----------
    mats : VehicleMatrices
        The vehicle.

    Returns
    -------
    numpy.ndarray (n, n)
        ``K + P^T diag(k_j) P`` (N/m).

    """
    k = np.array(mats.stiffness, float, copy=True)
    for p, kt in zip(mats.contact_dof, mats.contact_stiffness_n_m):
        k[p, p] += kt
    return k


def static_loads_per_g(mass, stiffness, contact_dof, contact_stiffness,
                       vertical) -> np.ndarray:
    """
    Return the static contact forces per unit gravity of a vehicle on a rigid road.

    Parameters
    ----------
    mass, stiffness : numpy.ndarray (n, n)
        The vehicle's own matrices.
    contact_dof : numpy.ndarray (w,) of int
        DOF of each contact.
    contact_stiffness : numpy.ndarray (w,)
        Contact springs (N/m, > 0).
    vertical : numpy.ndarray (n,)
        DOF displacements of a unit rigid vertical translation (1 for heave, 0 for
        rotations).

    Returns
    -------
    numpy.ndarray (w,)
        Force of each contact on the road divided by g (kg, positive downward).

    """
    kg = np.array(stiffness, float, copy=True)
    for p, kt in zip(contact_dof, contact_stiffness):
        kg[p, p] += kt
    q = np.linalg.solve(kg, -(mass @ vertical))
    return -np.asarray(contact_stiffness) * q[np.asarray(contact_dof)]


def register(name: str, *aliases: str):
    """
    Register a :class:`VehicleModel` subclass under its scenario ``model:`` name.

    Parameters
    ----------
    name : str
        The ``vehicle.model`` value that selects the class.
    *aliases : str
        Further names that select it.

    Returns
    -------
    callable
        Class decorator.

    """
    def deco(cls):
        cls.model_name = name
        for key in (name,) + aliases:
            _REGISTRY[key] = cls
        return cls
    return deco


def registered_models() -> tuple:
    """Return the registered ``model:`` names, sorted."""
    return tuple(sorted(_REGISTRY))


def vehicle_from_dict(d) -> VehicleModel:
    """
    Build a vehicle model from its scenario mapping.

    A mapping with a ``model`` key selects the registered class; without it the
    sprung-mass keys (``mass_kg``... or ``axles`` + ``offsets_m``) build a train.

    Parameters
    ----------
    d : dict
        The ``vehicle`` section of a scenario.

    Returns
    -------
    VehicleModel

    Raises
    ------
    ConfigError
        Not a mapping, or an unknown model name.

    """
    if isinstance(d, VehicleModel):
        return d
    if not isinstance(d, dict):
        msg = f'vehicle must be a mapping, got {type(d).__name__}: {d!r}'
        raise ConfigError(msg)
    name = d.get('model', 'train')
    if name not in _REGISTRY:
        msg = (f'vehicle.model={name!r} is not a known vehicle model; known: '
               f'{", ".join(registered_models())}')
        raise ConfigError(msg)
    return _REGISTRY[name].from_dict({k: v for k, v in d.items() if k != 'model'})


class AccelerometerSpec(NamedTuple):
    """An accelerometer as configured: ``name``, ``on`` ('body' | 'axle'), place."""

    name: str
    on: str
    position_m: float = 0.0
    axle: int = 0

    @classmethod
    def from_dict(cls, d, n_axles: int) -> 'AccelerometerSpec':
        """
        Build from ``{name, on, position_m}`` (body) or ``{name, on: axle, axle}``.

        Parameters
        ----------
        d : dict
            One entry of ``vehicle.accelerometers``.
        n_axles : int
            Number of axles, the range of ``axle``.

        Returns
        -------
        AccelerometerSpec

        Raises
        ------
        ConfigError
            Bad keys, empty name, unknown mount, axle index out of range.

        """
        if isinstance(d, dict):  # YAML 1.1 reads the bare key ``on`` as True
            d = {('on' if k is True else k): v for k, v in d.items()}
        check_keys('vehicle.accelerometers[]', d, ('name', 'on', 'position_m', 'axle'),
                   ('name', 'on'))
        name = d['name']
        if not isinstance(name, str) or not name or '/' in name:
            msg = (f'vehicle.accelerometers[].name={name!r} must be a non-empty name '
                   'without "/"')
            raise ConfigError(msg)
        on = d['on']
        if on not in ('body', 'axle'):
            msg = f'vehicle.accelerometers[{name}].on={on!r} must be body or axle'
            raise ConfigError(msg)
        pos = check_number(f'vehicle.accelerometers[{name}].position_m',
                           d.get('position_m', 0.0))
        axle = check_number(f'vehicle.accelerometers[{name}].axle', d.get('axle', 0),
                            low=0, high=n_axles - 1, integer=True)
        return cls(name, on, pos, axle)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        if self.on == 'axle':
            return {'name': self.name, 'on': 'axle', 'axle': self.axle}
        return {'name': self.name, 'on': 'body', 'position_m': self.position_m}


def parse_accelerometers(items, n_axles: int) -> tuple:
    """
    Return the accelerometer specs of a ``vehicle.accelerometers`` list (unique names).

    Parameters
    ----------
    items : list of dict or None
        The ``vehicle.accelerometers`` list.
    n_axles : int
        Number of axles of the vehicle.

    Returns
    -------
    tuple of AccelerometerSpec

    Raises
    ------
    ConfigError
        Not a list, or duplicate names.

    """
    if items is None:
        return ()
    if not isinstance(items, (list, tuple)):
        msg = f'vehicle.accelerometers={items!r} must be a list'
        raise ConfigError(msg)
    specs = tuple(a if isinstance(a, AccelerometerSpec)
                  else AccelerometerSpec.from_dict(a, n_axles) for a in items)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        msg = f'vehicle.accelerometers names {names!r} must be unique'
        raise ConfigError(msg)
    return specs
