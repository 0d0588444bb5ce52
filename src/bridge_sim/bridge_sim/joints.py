"""
Expansion joints: a smooth bump in the road at each support (or at given chainages).

Each joint is a raised-cosine bump of height ``h`` and length ``l`` centred on its
chainage ``x_j``: ``z = h/2 (1 + cos(2 pi (x - x_j) / l))`` for ``|x - x_j| < l/2``, zero
outside (half a cosine wave lifted to start and end at zero, with a continuous slope).
It stands for the step and gap of a deck joint at a support, the classic "bump at the
bridge entrance" excitation (e.g. Yang, Yau & Wu, *Vehicle-Bridge Interaction
Dynamics*, 2004, ch. 1). Scenario YAML: ``joints: {height_m, length_m}`` (one bump at
every support of the bridge) or ``joints: [{x_m, height_m, length_m}, ...]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridge_sim.errors import check_keys, check_number, ConfigError


@dataclass(frozen=True)
class Joint:
    """One bump: centre chainage ``x_m`` (m), ``height_m`` (m, + up), ``length_m`` (m)."""

    x_m: float
    height_m: float
    length_m: float

    def __post_init__(self):
        object.__setattr__(self, 'x_m', check_number('joints[].x_m', self.x_m))
        object.__setattr__(self, 'height_m', check_number(
            'joints[].height_m', self.height_m, low=-1.0, high=1.0))
        object.__setattr__(self, 'length_m', check_number(
            'joints[].length_m', self.length_m, low=0.0, low_open=True, high=100.0))

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'x_m': self.x_m, 'height_m': self.height_m, 'length_m': self.length_m}


@dataclass(frozen=True)
class JointsConfig:
    """
    Joints of a scenario: a bump at every support (``height_m`` != 0) and/or a list.

    ``height_m`` (m) and ``length_m`` (m) give the bump at each support; ``bumps`` lists
    further :class:`Joint` at chosen chainages. No joints by default.
    """

    height_m: float = 0.0
    length_m: float = 0.3
    bumps: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, 'height_m', check_number(
            'joints.height_m', self.height_m, low=-1.0, high=1.0))
        object.__setattr__(self, 'length_m', check_number(
            'joints.length_m', self.length_m, low=0.0, low_open=True, high=100.0))
        if not isinstance(self.bumps, (list, tuple)):
            msg = f'joints={self.bumps!r} must be a mapping or a list of bumps'
            raise ConfigError(msg)
        bumps = []
        for b in self.bumps:
            if not isinstance(b, Joint):
                check_keys('joints[]', b, ('x_m', 'height_m', 'length_m'),
                           ('x_m', 'height_m', 'length_m'))
                b = Joint(**b)
            bumps.append(b)
        object.__setattr__(self, 'bumps', tuple(bumps))

    @property
    def enabled(self):
        """Return True when there is at least one bump."""
        return self.height_m != 0.0 or bool(self.bumps)

    def resolve(self, support_x_m) -> tuple:
        """
        Return all bumps, those at the supports first.

        Parameters
        ----------
        support_x_m : sequence of float
            Support chainages of the bridge (m).

        Returns
        -------
        tuple of Joint

        """
        at = () if self.height_m == 0.0 else tuple(
            Joint(x, self.height_m, self.length_m) for x in support_x_m)
        return at + self.bumps

    @classmethod
    def from_dict(cls, d):
        """Build from ``None``, ``{height_m, length_m}`` or a list of bumps."""
        if d is None:
            return cls()
        if isinstance(d, (list, tuple)):
            return cls(bumps=tuple(d))
        check_keys('joints', d, ('height_m', 'length_m', 'bumps'))
        d = dict(d)
        if 'bumps' in d:
            d['bumps'] = tuple(d['bumps'] or ())
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'height_m': self.height_m, 'length_m': self.length_m,
                'bumps': [b.to_dict() for b in self.bumps]}


def bump_profile(joints, x_m) -> tuple:
    """
    Return the elevation and slope of the bumps at chainages ``x_m``.

    Parameters
    ----------
    joints : sequence of Joint
        The bumps.
    x_m : array_like
        Chainages (m).

    Returns
    -------
    z_m, dz_dx : numpy.ndarray
        Elevation (m, + up) and slope, the shape of ``x_m``.

    """
    x = np.asarray(x_m, float)
    z = np.zeros_like(x)
    dz = np.zeros_like(x)
    for b in joints:
        s = x - b.x_m
        inside = np.abs(s) < 0.5 * b.length_m
        k = 2.0 * np.pi / b.length_m
        z += np.where(inside, 0.5 * b.height_m * (1.0 + np.cos(k * s)), 0.0)
        dz += np.where(inside, -0.5 * b.height_m * k * np.sin(k * s), 0.0)
    return z, dz
