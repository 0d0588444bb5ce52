"""
Scenarios: bridge, test vehicle, road, traffic and run settings in one frozen record.

A scenario is stored as YAML (the named ones in ``bridge_sim/scenarios/*.yaml``; a copy
travels inside recorded bags so that replay can rebuild the bridge). Top-level keys:

``name``, ``description``, ``bridge`` (:class:`~bridge_sim.beam.BeamConfig`), ``vehicle``
(a :class:`~bridge_sim.vehicles.VehicleModel` chosen by its ``model`` key: the sprung-mass
``train`` by default, ``two_axle``), ``speed_m_s``, ``speed_variation``
(relative amplitude of a sinusoidal speed variation, 0 = constant speed),
``speed_variation_cycles`` (cycles over the run), ``approach_m`` / ``exit_m`` (run from
chainage ``-approach_m`` for the first axle to ``L + exit_m`` for the last; default 5 m
each), ``dt_s``, ``gravity_m_s2``, ``roughness``
(:class:`~bridge_sim.roughness.RoughnessConfig`; a measured ``profile_csv`` resolves
against the YAML's folder), ``joints`` (:class:`~bridge_sim.joints.JointsConfig`),
``traffic``
(:class:`~bridge_sim.traffic.TrafficConfig`, the paper's accompanying vehicles),
``traffic_stream`` (:class:`~bridge_sim.traffic.TrafficStreamConfig`, Poisson traffic in
both directions), ``ambient`` (:class:`AmbientConfig`, random distributed load on the
deck standing for wind and micro-tremor), ``seed`` and ``redraw_per_pass`` (new
roughness/traffic/ambient draws for each ``pass_index``: independent random streams).
Unknown keys are rejected; every error names the key and the value.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml

from bridge_sim.beam import BeamConfig, RayleighDamping
from bridge_sim.errors import check_keys, check_number, ConfigError, ScenarioError
from bridge_sim.joints import JointsConfig
from bridge_sim.roughness import RoughnessConfig
from bridge_sim.traffic import TrafficConfig, TrafficStreamConfig
from bridge_sim.vehicles import vehicle_from_dict, VehicleModel

SCENARIO_DIR = Path(__file__).resolve().parent / 'scenarios'

_KEYS = ('name', 'description', 'bridge', 'vehicle', 'speed_m_s', 'speed_variation',
         'speed_variation_cycles', 'approach_m', 'exit_m', 'dt_s', 'gravity_m_s2',
         'roughness', 'joints', 'traffic', 'traffic_stream', 'ambient', 'seed',
         'redraw_per_pass')


@dataclass(frozen=True)
class AmbientConfig:
    """
    Ambient excitation: a random vertical load on the deck (off when the PSD is 0).

    The load is spatially uncorrelated with one-sided PSD ``psd_n2_per_m_hz``
    (N^2 / (m Hz)), flat over ``band_hz`` (Hz); it is lumped to the nodes (node i gets
    a force of PSD ``psd * h_i`` with ``h_i`` its tributary length), so modal forces do
    not depend on the mesh. Mode k (mass-normalised, damping ratio zeta_k) then
    vibrates with variance ``psd / (8 m zeta_k w_k^3)`` and the deck's acceleration rms
    near its peak is about ``sqrt(w_1 psd / (4 zeta_1 m^2 L))`` for a simply supported
    span (e.g. 1e-3 m/s^2 for psd = 0.1 on the paper's bridge at 2 % damping). The
    bridge is driven for ``spinup_s`` before the run starts (vehicles held at their
    start positions) so that the vibration is stationary when the run begins. Give the
    bridge damping: without it the response grows without bound.
    """

    psd_n2_per_m_hz: float = 0.0
    band_hz: tuple = (0.5, 50.0)
    spinup_s: float = 20.0

    def __post_init__(self):
        object.__setattr__(self, 'psd_n2_per_m_hz', check_number(
            'ambient.psd_n2_per_m_hz', self.psd_n2_per_m_hz, low=0.0))
        band = self.band_hz
        if not isinstance(band, (list, tuple)) or len(band) != 2:
            msg = f'ambient.band_hz={band!r} must be a pair (low, high) in Hz'
            raise ConfigError(msg)
        lo = check_number('ambient.band_hz[0]', band[0], low=0.0)
        hi = check_number('ambient.band_hz[1]', band[1], low=lo, low_open=True)
        object.__setattr__(self, 'band_hz', (lo, hi))
        object.__setattr__(self, 'spinup_s', check_number('ambient.spinup_s', self.spinup_s,
                                                          low=0.0, high=1e4))

    @property
    def enabled(self):
        """Return True when the load is non-zero."""
        return self.psd_n2_per_m_hz > 0.0

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with keys ``psd_n2_per_m_hz``, ``band_hz``, ``spinup_s``."""
        if d is None:
            return cls()
        check_keys('ambient', d, ('psd_n2_per_m_hz', 'band_hz', 'spinup_s'))
        d = dict(d)
        if isinstance(d.get('band_hz'), list):
            d['band_hz'] = tuple(d['band_hz'])
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'psd_n2_per_m_hz': self.psd_n2_per_m_hz, 'band_hz': list(self.band_hz),
                'spinup_s': self.spinup_s}


@dataclass(frozen=True)
class Scenario:
    """One simulated drive: bridge, vehicle, road, traffic, speed history and time step."""

    name: str
    bridge: BeamConfig
    vehicle: VehicleModel
    speed_m_s: float = 2.0
    speed_variation: float = 0.0
    speed_variation_cycles: float = 1.0
    approach_m: float = 5.0
    exit_m: float = 5.0
    dt_s: float = 0.001
    gravity_m_s2: float = 9.81
    roughness: RoughnessConfig = field(default_factory=RoughnessConfig)
    joints: JointsConfig = field(default_factory=JointsConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    traffic_stream: TrafficStreamConfig = field(default_factory=TrafficStreamConfig)
    ambient: AmbientConfig = field(default_factory=AmbientConfig)
    seed: int = 0
    redraw_per_pass: bool = False
    description: str = ''

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            msg = f'name={self.name!r} must be a non-empty string'
            raise ConfigError(msg)
        if not isinstance(self.description, str):
            msg = f'description={self.description!r} must be a string'
            raise ConfigError(msg)
        for key, kind in (('bridge', BeamConfig), ('vehicle', VehicleModel),
                          ('roughness', RoughnessConfig), ('joints', JointsConfig),
                          ('traffic', TrafficConfig),
                          ('traffic_stream', TrafficStreamConfig),
                          ('ambient', AmbientConfig)):
            if not isinstance(getattr(self, key), kind):
                msg = f'{key}={getattr(self, key)!r} must be a {kind.__name__}'
                raise ConfigError(msg)
        checks = {
            'speed_m_s': dict(low=0.0, low_open=True, high=100.0),
            'speed_variation': dict(low=0.0, high=0.9),
            'speed_variation_cycles': dict(low=0.0, low_open=True, high=1000.0),
            'approach_m': dict(low=0.0, high=1e4),
            'exit_m': dict(low=0.0, high=1e4),
            'dt_s': dict(low=0.0, low_open=True, high=0.1),
            'gravity_m_s2': dict(low=0.0, high=100.0),
        }
        for key, rng in checks.items():
            object.__setattr__(self, key, check_number(key, getattr(self, key), **rng))
        object.__setattr__(self, 'seed', check_number('seed', self.seed, low=0,
                                                      high=2 ** 63 - 1, integer=True))
        if not isinstance(self.redraw_per_pass, bool):
            msg = f'redraw_per_pass={self.redraw_per_pass!r} must be true or false'
            raise ConfigError(msg)

    @classmethod
    def from_dict(cls, d, base_dir=None):
        """
        Build from a mapping as written by :meth:`to_dict` (unknown keys rejected).

        Relative file paths (``roughness.profile_csv``) resolve against ``base_dir``
        (default: the working directory).
        """
        check_keys('scenario', d, _KEYS, ('name', 'bridge', 'vehicle'))
        d = dict(d)
        d['bridge'] = BeamConfig.from_dict(d['bridge'])
        d['vehicle'] = vehicle_from_dict(d['vehicle'])
        if 'roughness' in d:
            d['roughness'] = RoughnessConfig.from_dict(d['roughness'], base_dir)
        if 'joints' in d:
            d['joints'] = JointsConfig.from_dict(d['joints'])
        if 'traffic' in d:
            d['traffic'] = TrafficConfig.from_dict(d['traffic'])
        if 'traffic_stream' in d:
            d['traffic_stream'] = TrafficStreamConfig.from_dict(d['traffic_stream'])
        if 'ambient' in d:
            d['ambient'] = AmbientConfig.from_dict(d['ambient'])
        return cls(**d)

    def to_dict(self):
        """Return a plain, YAML-safe mapping that :meth:`from_dict` turns back into self."""
        return {
            'name': self.name,
            'description': self.description,
            'bridge': self.bridge.to_dict(),
            'vehicle': self.vehicle.to_dict(),
            'speed_m_s': self.speed_m_s,
            'speed_variation': self.speed_variation,
            'speed_variation_cycles': self.speed_variation_cycles,
            'approach_m': self.approach_m,
            'exit_m': self.exit_m,
            'dt_s': self.dt_s,
            'gravity_m_s2': self.gravity_m_s2,
            'roughness': self.roughness.to_dict(),
            'traffic': self.traffic.to_dict(),
            'traffic_stream': self.traffic_stream.to_dict(),
            'ambient': self.ambient.to_dict(),
            'seed': self.seed,
            'redraw_per_pass': self.redraw_per_pass,
        } | ({'joints': self.joints.to_dict()} if self.joints.enabled else {})

    def to_yaml(self):
        """Return the scenario as a YAML document."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    @classmethod
    def from_yaml(cls, text):
        """Parse a YAML document written by :meth:`to_yaml` (or by hand)."""
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as err:
            msg = f'scenario YAML does not parse: {err}'
            raise ScenarioError(msg) from None
        return cls.from_dict(data)

    def with_overrides(self, **overrides):
        """Return a copy with overrides applied (see :func:`load_scenario`)."""
        return _apply_overrides(self, overrides)


def list_scenarios():
    """Return the sorted names of the scenarios shipped in ``bridge_sim/scenarios``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml'))


def _apply_overrides(sc, overrides):
    direct = ('name', 'description', 'speed_m_s', 'speed_variation', 'speed_variation_cycles',
              'approach_m', 'exit_m', 'dt_s', 'gravity_m_s2', 'seed', 'redraw_per_pass')
    changes = {}
    for key, value in overrides.items():
        if key in direct:
            changes[key] = value
        elif key in ('roughness', 'roughness_class'):
            if isinstance(value, dict):
                changes['roughness'] = RoughnessConfig.from_dict(value)
            else:
                changes['roughness'] = replace(changes.get('roughness', sc.roughness),
                                               road_class=value)
        elif key == 'traffic':
            if isinstance(value, dict):
                changes['traffic'] = TrafficConfig.from_dict(value)
            else:
                changes['traffic'] = replace(changes.get('traffic', sc.traffic), enabled=value)
        elif key == 'traffic_stream':
            if isinstance(value, dict):
                changes['traffic_stream'] = TrafficStreamConfig.from_dict(value)
            else:
                changes['traffic_stream'] = replace(
                    changes.get('traffic_stream', sc.traffic_stream),
                    rate_per_lane_hz=0.0 if value is None else value)
        elif key == 'ambient':
            if isinstance(value, dict):
                changes['ambient'] = AmbientConfig.from_dict(value)
            else:
                changes['ambient'] = replace(changes.get('ambient', sc.ambient),
                                             psd_n2_per_m_hz=0.0 if value is None else value)
        elif key in ('damping_ratio', 'bridge_damping_ratio'):
            bridge = changes.get('bridge', sc.bridge)
            if value is None or value == 0:
                damping = None
            else:
                r = check_number(key, value, low=0.0, high=1.0, high_open=True)
                modes = bridge.damping.modes if bridge.damping is not None else (1, 2)
                damping = RayleighDamping((r, r), modes)
            changes['bridge'] = replace(bridge, damping=damping)
        elif key == 'n_elements':
            changes['bridge'] = replace(changes.get('bridge', sc.bridge), n_elements=value)
        elif key == 'vehicle':
            changes['vehicle'] = vehicle_from_dict(value)
        elif key == 'joints':
            changes['joints'] = (value if isinstance(value, JointsConfig)
                                 else JointsConfig.from_dict(value))
        elif key == 'bridge':
            changes['bridge'] = BeamConfig.from_dict(value)
        else:
            allowed = direct + ('roughness', 'roughness_class', 'joints', 'traffic',
                                'traffic_stream', 'ambient',
                                'damping_ratio',
                                'bridge_damping_ratio', 'n_elements', 'vehicle', 'bridge')
            msg = (f'unknown scenario override {key}={value!r}; allowed: '
                   f'{", ".join(allowed)}')
            raise ScenarioError(msg)
    return replace(sc, **changes)


def load_scenario(name_or_path, **overrides):
    """
    Load a named scenario (see :func:`list_scenarios`) or a YAML file, then override.

    Overrides: any top-level scalar (``speed_m_s``, ``dt_s``, ``approach_m``, ``exit_m``,
    ``speed_variation``, ``speed_variation_cycles``, ``gravity_m_s2``, ``seed``,
    ``redraw_per_pass``, ``name``, ``description``); ``roughness`` (class ``'none'``,
    ``'A'``..``'H'`` or a mapping); ``traffic`` (bool or mapping); ``traffic_stream``
    (arrival rate per lane in 1/s, 0 or None = off, or a mapping); ``ambient`` (load PSD
    in N^2 / (m Hz), 0 or None = off, or a mapping); ``damping_ratio``
    (bridge Rayleigh damping, the same ratio at both fitted modes; 0 or None = undamped);
    ``n_elements``; ``vehicle`` / ``bridge`` / ``joints`` (mappings; ``joints`` also a
    list of bumps or None).
    """
    if isinstance(name_or_path, Scenario):
        return _apply_overrides(name_or_path, overrides)
    text = str(name_or_path)
    path = SCENARIO_DIR / f'{text}.yaml'
    if not path.is_file():
        path = Path(text)
    if not path.is_file():
        msg = (f'scenario {text!r} is neither a named scenario ({", ".join(list_scenarios())})'
               ' nor a YAML file')
        raise ScenarioError(msg)
    try:
        data = yaml.safe_load(path.read_text())
        if isinstance(data, dict) and 'name' not in data:
            data['name'] = path.stem
        sc = Scenario.from_dict(data, base_dir=path.resolve().parent)
    except yaml.YAMLError as err:
        msg = f'{path}: scenario YAML does not parse: {err}'
        raise ScenarioError(msg) from None
    except ConfigError as err:
        msg = f'{path}: {err}'
        raise ScenarioError(msg) from None
    return _apply_overrides(sc, overrides)
