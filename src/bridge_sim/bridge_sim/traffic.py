"""
Accompanying random traffic: the seed paper's Table 2 and a Poisson traffic stream.

Table 2 (:class:`TrafficConfig`)
--------------------------------
Each accompanying vehicle is a sprung mass (default 1000 kg on 170 kN/m, undamped)
moving at its own constant speed. ``spacing_m`` is its chainage minus the chainage of
the test vehicle's first axle at the instant that axle enters the bridge (chainage 0):
positive ahead of the test vehicle, negative behind. Speeds not given are drawn
uniformly from ``speed_range_m_s`` (default 1-4 m/s) with a seeded
``numpy.random.Generator``. Vehicles enter and leave the bridge independently; off the
bridge they ride on the (possibly rough) road and do not load the deck.

Traffic stream (:class:`TrafficStreamConfig`)
---------------------------------------------
The excitation that keeps a damped bridge vibrating in service: other vehicles arriving
at random on each lane, a Poisson process of ``rate_per_lane_hz`` arrivals per second
(exponential headways, independent lanes). A lane runs ``'forward'`` (entering at
chainage 0, leaving at L) or ``'reverse'`` (entering at L, leaving at 0). Each vehicle
draws, uniformly and independently, a mass from ``mass_range_kg``, a suspension
frequency from ``frequency_range_hz`` (stiffness ``m (2 pi f)^2``) and a constant speed
from ``speed_range_m_s``; its suspension damping ratio is ``damping_ratio``. Arrivals
(times at which a vehicle reaches its entry support) are drawn over
``[-spinup_s, T_run]`` relative to the start of the run, so the stream has been flowing
for ``spinup_s`` when the test vehicle starts (the bridge's random vibration is then
stationary: give ``spinup_s`` several ``1 / (zeta_1 omega_1)``, 2 s for the paper's
bridge at 2 % damping). A vehicle appears ``lead_m`` before its entry support, drives
through and parks ``lead_m`` beyond the exit (off the deck it does not load the bridge).
Lanes share one road profile, and vehicles of one lane may overlap (Poisson traffic;
no car following). Draws come from a seeded ``numpy.random.Generator``.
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
    """
    Return the accompanying vehicles of ``config`` with speeds drawn from ``rng``.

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


LANES = ('forward', 'reverse')


def _pair(name, value, *, low, high, low_open=False):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        msg = f'{name}={value!r} must be a pair (low, high)'
        raise ConfigError(msg)
    lo = check_number(f'{name}[0]', value[0], low=low, high=high, low_open=low_open)
    hi = check_number(f'{name}[1]', value[1], low=lo, high=high)
    return (lo, hi)


@dataclass(frozen=True)
class TrafficStreamConfig:
    """
    Poisson stream of other vehicles on one or two lanes (off while the rate is 0).

    See the module notes. Units: ``rate_per_lane_hz`` arrivals per second and lane;
    masses kg; suspension frequencies Hz; speeds m/s; ``spinup_s`` s; ``lead_m`` m.
    """

    rate_per_lane_hz: float = 0.0
    lanes: tuple = LANES
    mass_range_kg: tuple = (800.0, 2000.0)
    frequency_range_hz: tuple = (1.5, 3.0)
    damping_ratio: float = 0.1
    speed_range_m_s: tuple = (8.0, 15.0)
    spinup_s: float = 30.0
    lead_m: float = 5.0

    def __post_init__(self):
        object.__setattr__(self, 'rate_per_lane_hz', check_number(
            'traffic_stream.rate_per_lane_hz', self.rate_per_lane_hz, low=0.0, high=100.0))
        lanes = self.lanes
        if isinstance(lanes, str) or not isinstance(lanes, (list, tuple)) or not lanes or any(
                lane not in LANES for lane in lanes):
            shown = list(lanes) if isinstance(lanes, (list, tuple)) else lanes
            msg = (f'traffic_stream.lanes={shown!r} must be a non-empty list of '
                   f'{", ".join(LANES)}')
            raise ConfigError(msg)
        object.__setattr__(self, 'lanes', tuple(lanes))
        object.__setattr__(self, 'mass_range_kg', _pair(
            'traffic_stream.mass_range_kg', self.mass_range_kg, low=0.0, high=1e6,
            low_open=True))
        object.__setattr__(self, 'frequency_range_hz', _pair(
            'traffic_stream.frequency_range_hz', self.frequency_range_hz, low=0.0, high=1e3,
            low_open=True))
        object.__setattr__(self, 'speed_range_m_s', _pair(
            'traffic_stream.speed_range_m_s', self.speed_range_m_s, low=0.0, high=100.0,
            low_open=True))
        object.__setattr__(self, 'damping_ratio', check_number(
            'traffic_stream.damping_ratio', self.damping_ratio, low=0.0, high=1.0))
        object.__setattr__(self, 'spinup_s', check_number(
            'traffic_stream.spinup_s', self.spinup_s, low=0.0, high=1e4))
        object.__setattr__(self, 'lead_m', check_number(
            'traffic_stream.lead_m', self.lead_m, low=0.0, high=1e4))

    @property
    def enabled(self):
        """Return True when vehicles arrive (``rate_per_lane_hz > 0``)."""
        return self.rate_per_lane_hz > 0.0

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with the field names as keys (None: off)."""
        if d is None:
            return cls()
        check_keys('traffic_stream', d, ('rate_per_lane_hz', 'lanes', 'mass_range_kg',
                                         'frequency_range_hz', 'damping_ratio',
                                         'speed_range_m_s', 'spinup_s', 'lead_m'))
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'rate_per_lane_hz': self.rate_per_lane_hz, 'lanes': list(self.lanes),
                'mass_range_kg': list(self.mass_range_kg),
                'frequency_range_hz': list(self.frequency_range_hz),
                'damping_ratio': self.damping_ratio,
                'speed_range_m_s': list(self.speed_range_m_s), 'spinup_s': self.spinup_s,
                'lead_m': self.lead_m}


@dataclass(frozen=True)
class StreamVehicle:
    """
    A drawn stream vehicle: sprung mass, speed (m/s, > 0), lane and entry time.

    ``entry_time_s`` is when it reaches its entry support (chainage 0 for ``'forward'``,
    L for ``'reverse'``), relative to the start of the run.
    """

    vehicle: SprungMass
    speed_m_s: float
    lane: str
    entry_time_s: float

    @property
    def direction(self):
        """Return +1 (forward, 0 -> L) or -1 (reverse, L -> 0)."""
        return 1.0 if self.lane == 'forward' else -1.0

    def motion(self, t_s, length_m, lead_m):
        """
        Return (chainage in m, signed speed in m/s) at times ``t_s`` (s, run clock).

        The vehicle waits ``lead_m`` before its entry support until it starts, drives
        through at constant speed and parks ``lead_m`` beyond its exit support.
        """
        t = np.asarray(t_s, float)
        travel = self.speed_m_s * (t - self.entry_time_s)        # distance past entry
        s = np.clip(travel, -lead_m, length_m + lead_m)
        moving = (travel > -lead_m) & (travel < length_m + lead_m)
        v = np.where(moving, self.direction * self.speed_m_s, 0.0)
        x = s if self.lane == 'forward' else length_m - s
        return x, v


def draw_stream(config, rng, *, t_end_s, length_m):
    """
    Draw the stream vehicles of ``config`` arriving over ``[-spinup_s, t_end_s]``.

    Per lane, in ``config.lanes`` order: arrival times of a Poisson process (cumulative
    exponential headways of mean ``1 / rate``); then per vehicle a uniform mass,
    suspension frequency and speed. Returns a tuple of :class:`StreamVehicle` sorted by
    lane then entry time (``()`` when the rate is 0).
    """
    if not config.enabled:
        return ()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    t0 = -config.spinup_s
    span = float(t_end_s) - t0
    out = []
    zeta = config.damping_ratio
    for lane in config.lanes:
        times = []
        t = t0 + rng.exponential(1.0 / config.rate_per_lane_hz)
        while t <= t0 + span:
            times.append(t)
            t += rng.exponential(1.0 / config.rate_per_lane_hz)
        n = len(times)
        mass = rng.uniform(*config.mass_range_kg, n)
        freq = rng.uniform(*config.frequency_range_hz, n)
        speed = rng.uniform(*config.speed_range_m_s, n)
        for tk, m, f, v in zip(times, mass, freq, speed):
            k = m * (2.0 * np.pi * f) ** 2
            c = 2.0 * zeta * np.sqrt(k * m)
            out.append(StreamVehicle(SprungMass(float(m), float(k), float(c)), float(v), lane,
                                     float(tk)))
    return tuple(out)
