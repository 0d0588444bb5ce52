"""
Estimation results: frozen dataclasses and the JSON schema ``modeshape_estimator/result/v1``.

Document layout (keys in this order; ``null`` where a value is unknown)::

    {
      "schema": "modeshape_estimator/result/v1",
      "passage": {"id", "start_stamp_ns", "end_stamp_ns", "samples", "sample_rate_hz",
                  "speed_mean_m_s", "speed_std_m_s", "bridge_length_m",
                  "gaps": [{"start_stamp_ns", "duration_s"}], "source",
                  "duplicates", "resampled", "margin_before_s", "margin_after_s",
                  "direction", "tilt_deg"},
      "vehicle_frequency_hz", "vehicle_frequency_source",
      "modes": [{"mode", "frequency_hz", "positions_m": [], "shape": [], "envelope": [],
                 "mac", "paper_mac",
                 "peak_frequency_hz", "band_hz": [lo, hi], "snr", "amplitude_m_s2",
                 "reference_frequency_hz", "reference_shape": [],
                 "unloaded_frequency_hz", "frequency_shift_hz", "half_energy_ratio",
                 "support_level"}],
      "warnings": []
    }

``shape`` is signed with ``max |value| = 1`` (first lobe positive); ``envelope`` is the raw
instantaneous amplitude in m/s^2 at the same positions, in bridge chainage (0 at the
chainage-0 support) whichever ``direction`` the passage crossed in (``forward``: chainage
rising, ``reverse``: falling). ``tilt_deg`` is the angle between the measured gravity
direction and the IMU's z axis (null for a single-axis input). ``mac = (a.b)^2 / ((a.a)(b.b))``,
``paper_mac = |a.b| / (|a| |b|)`` (seed paper Eq. 39); both null without a reference.
Fields after ``paper_mac`` (and after ``source``) extend the schema; readers must ignore
unknown keys, writers never rename.
"""
from dataclasses import dataclass, field
import json
import math
from typing import Any, Dict, Optional, Sequence

from .errors import ResultFormatError

__all__ = ['EstimationResult', 'find_mode', 'GapInfo', 'ModeResult', 'PassageInfo', 'SCHEMA']

SCHEMA = 'modeshape_estimator/result/v1'


def _f(x):
    """Float for JSON: None for None/nan/inf."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _floats(xs):
    return [_f(x) for x in xs]


def _req(d, key, where):
    try:
        return d[key]
    except (KeyError, TypeError):
        msg = f'{where}: missing key {key!r}'
        raise ResultFormatError(msg) from None


def _opt_float(v):
    return None if v is None else float(v)


def find_mode(modes: Sequence['ModeResult'], n: int) -> 'ModeResult':
    """
    Return the entry of ``modes`` whose ``mode`` is ``n``; KeyError naming the modes held.

    Parameters
    ----------
    modes : sequence of ModeResult
        Modes to search.
    n : int
        Mode number.

    Returns
    -------
    ModeResult
        The mode.

    Raises
    ------
    KeyError
        If no entry has mode ``n``.

    """
    for m in modes:
        if m.mode == n:
            return m
    msg = f'mode {n} not in the result (modes {[m.mode for m in modes]})'
    raise KeyError(msg)


@dataclass(frozen=True)
class GapInfo:
    """A gap in the IMU stamps."""

    start_stamp_ns: int
    duration_s: float

    def to_dict(self) -> Dict[str, Any]:
        """Return the JSON object."""
        return {'start_stamp_ns': int(self.start_stamp_ns), 'duration_s': _f(self.duration_s)}

    @classmethod
    def from_dict(cls, d: Dict[str, Any]):
        """Build from the JSON object."""
        return cls(int(_req(d, 'start_stamp_ns', 'gap')), float(_req(d, 'duration_s', 'gap')))


@dataclass(frozen=True)
class PassageInfo:
    """What the result says about the passage it came from."""

    id: int
    start_stamp_ns: int
    end_stamp_ns: int
    samples: int
    sample_rate_hz: float
    speed_mean_m_s: Optional[float]
    speed_std_m_s: Optional[float]
    bridge_length_m: float
    gaps: tuple = ()
    source: str = ''
    duplicates: int = 0
    resampled: bool = False
    margin_before_s: Optional[float] = None
    margin_after_s: Optional[float] = None
    direction: str = 'forward'
    tilt_deg: Optional[float] = None

    @classmethod
    def from_passage(cls, p) -> 'PassageInfo':
        """Summarise a :class:`~modeshape_estimator.passage.Passage`."""
        return cls(id=int(p.index), start_stamp_ns=int(p.start_stamp_ns),
                   end_stamp_ns=int(p.end_stamp_ns), samples=int(p.samples),
                   sample_rate_hz=float(p.fs_hz), speed_mean_m_s=_f(p.speed_mean_m_s),
                   speed_std_m_s=_f(p.speed_std_m_s), bridge_length_m=float(p.bridge_length_m),
                   gaps=tuple(GapInfo(int(g.start_stamp_ns), float(g.duration_s))
                              for g in p.gaps),
                   source=str(p.source), duplicates=int(p.duplicates),
                   resampled=bool(p.resampled), margin_before_s=_f(p.margin_before_s),
                   margin_after_s=_f(p.margin_after_s),
                   direction=str(p.direction),
                   tilt_deg=_f(p.tilt_deg))

    def to_dict(self) -> Dict[str, Any]:
        """Return the JSON object."""
        return {'id': int(self.id), 'start_stamp_ns': int(self.start_stamp_ns),
                'end_stamp_ns': int(self.end_stamp_ns), 'samples': int(self.samples),
                'sample_rate_hz': _f(self.sample_rate_hz),
                'speed_mean_m_s': _f(self.speed_mean_m_s),
                'speed_std_m_s': _f(self.speed_std_m_s),
                'bridge_length_m': _f(self.bridge_length_m),
                'gaps': [g.to_dict() for g in self.gaps], 'source': self.source,
                'duplicates': int(self.duplicates), 'resampled': bool(self.resampled),
                'margin_before_s': _f(self.margin_before_s),
                'margin_after_s': _f(self.margin_after_s),
                'direction': str(self.direction), 'tilt_deg': _f(self.tilt_deg)}

    @classmethod
    def from_dict(cls, d: Dict[str, Any]):
        """Build from the JSON object."""
        w = 'passage'
        return cls(id=int(_req(d, 'id', w)), start_stamp_ns=int(_req(d, 'start_stamp_ns', w)),
                   end_stamp_ns=int(_req(d, 'end_stamp_ns', w)),
                   samples=int(_req(d, 'samples', w)),
                   sample_rate_hz=float(_req(d, 'sample_rate_hz', w)),
                   speed_mean_m_s=_opt_float(_req(d, 'speed_mean_m_s', w)),
                   speed_std_m_s=_opt_float(_req(d, 'speed_std_m_s', w)),
                   bridge_length_m=float(_req(d, 'bridge_length_m', w)),
                   gaps=tuple(GapInfo.from_dict(g) for g in _req(d, 'gaps', w)),
                   source=str(_req(d, 'source', w)), duplicates=int(d.get('duplicates', 0)),
                   resampled=bool(d.get('resampled', False)),
                   margin_before_s=_opt_float(d.get('margin_before_s')),
                   margin_after_s=_opt_float(d.get('margin_after_s')),
                   direction=str(d.get('direction', 'forward')),
                   tilt_deg=_opt_float(d.get('tilt_deg')))


@dataclass(frozen=True)
class ModeResult:
    """One estimated mode."""

    mode: int
    frequency_hz: float
    positions_m: tuple
    shape: tuple
    envelope: tuple
    mac: Optional[float] = None
    paper_mac: Optional[float] = None
    peak_frequency_hz: Optional[float] = None      # spectrum peak before refinement
    band_hz: Optional[tuple] = None                # (lo, hi) of the band-pass
    snr: Optional[float] = None                    # local SNR of the spectrum peak
    amplitude_m_s2: Optional[float] = None         # max |signed component| on the bridge
    reference_frequency_hz: Optional[float] = None
    reference_shape: Optional[tuple] = None        # normalised like ``shape``
    unloaded_frequency_hz: Optional[float] = None  # extrapolated to the vehicle at a node
    frequency_shift_hz: Optional[float] = None     # rise where the shape peaks (vehicle)
    half_energy_ratio: Optional[float] = None      # energy 2nd half / 1st half of the span
    support_level: Optional[float] = None          # |component| at the supports / its max
    trusted: Optional[bool] = None                 # trust.mode_trust verdict
    trust: Optional[dict] = None                   # trust.Trust.to_dict()

    def to_dict(self) -> Dict[str, Any]:
        """Return the JSON object."""
        return {'mode': int(self.mode), 'frequency_hz': _f(self.frequency_hz),
                'positions_m': _floats(self.positions_m), 'shape': _floats(self.shape),
                'envelope': _floats(self.envelope), 'mac': _f(self.mac),
                'paper_mac': _f(self.paper_mac),
                'peak_frequency_hz': _f(self.peak_frequency_hz),
                'band_hz': None if self.band_hz is None else _floats(self.band_hz),
                'snr': _f(self.snr), 'amplitude_m_s2': _f(self.amplitude_m_s2),
                'reference_frequency_hz': _f(self.reference_frequency_hz),
                'reference_shape': (None if self.reference_shape is None
                                    else _floats(self.reference_shape)),
                'unloaded_frequency_hz': _f(self.unloaded_frequency_hz),
                'frequency_shift_hz': _f(self.frequency_shift_hz),
                'half_energy_ratio': _f(self.half_energy_ratio),
                'support_level': _f(self.support_level),
                'trusted': self.trusted, 'trust': self.trust}

    @classmethod
    def from_dict(cls, d: Dict[str, Any]):
        """Build from the JSON object."""
        w = 'mode'

        def tup(v):
            return None if v is None else tuple(_opt_float(x) for x in v)

        return cls(mode=int(_req(d, 'mode', w)),
                   frequency_hz=float(_req(d, 'frequency_hz', w)),
                   positions_m=tup(_req(d, 'positions_m', w)), shape=tup(_req(d, 'shape', w)),
                   envelope=tup(_req(d, 'envelope', w)), mac=_opt_float(_req(d, 'mac', w)),
                   paper_mac=_opt_float(_req(d, 'paper_mac', w)),
                   peak_frequency_hz=_opt_float(d.get('peak_frequency_hz')),
                   band_hz=tup(d.get('band_hz')), snr=_opt_float(d.get('snr')),
                   amplitude_m_s2=_opt_float(d.get('amplitude_m_s2')),
                   reference_frequency_hz=_opt_float(d.get('reference_frequency_hz')),
                   reference_shape=tup(d.get('reference_shape')),
                   unloaded_frequency_hz=_opt_float(d.get('unloaded_frequency_hz')),
                   frequency_shift_hz=_opt_float(d.get('frequency_shift_hz')),
                   half_energy_ratio=_opt_float(d.get('half_energy_ratio')),
                   support_level=_opt_float(d.get('support_level')),
                   trusted=d.get('trusted'), trust=d.get('trust'))


@dataclass(frozen=True)
class EstimationResult:
    """
    Result of one passage (see the module notes for the JSON layout).

    ``spectrum`` (an ``identification.Spectrum`` of the bridge part, for ``plots``) is kept in
    memory only: it is not serialised and ignored by ``==``.
    """

    passage: PassageInfo
    vehicle_frequency_hz: Optional[float]
    modes: tuple
    warnings: tuple = ()
    vehicle_frequency_source: Optional[str] = None
    schema: str = SCHEMA
    spectrum: object = field(default=None, compare=False, repr=False)

    def mode(self, n: int) -> 'ModeResult':
        """Return the :class:`ModeResult` of mode number ``n``."""
        return find_mode(self.modes, n)

    def to_dict(self) -> Dict[str, Any]:
        """Return the JSON document as a dict."""
        return {'schema': self.schema, 'passage': self.passage.to_dict(),
                'vehicle_frequency_hz': _f(self.vehicle_frequency_hz),
                'vehicle_frequency_source': self.vehicle_frequency_source,
                'modes': [m.to_dict() for m in self.modes],
                'warnings': [str(w) for w in self.warnings]}

    def to_json(self, *, indent: Optional[int] = None) -> str:
        """Serialise to JSON text (strict: no NaN)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: Dict[str, Any]):
        """Build from the JSON document (dict); checks the schema name."""
        schema = _req(d, 'schema', 'result')
        if schema != SCHEMA:
            msg = f'schema {schema!r} is not {SCHEMA!r}'
            raise ResultFormatError(msg)
        try:
            return cls(passage=PassageInfo.from_dict(_req(d, 'passage', 'result')),
                       vehicle_frequency_hz=_opt_float(_req(d, 'vehicle_frequency_hz',
                                                            'result')),
                       modes=tuple(ModeResult.from_dict(m) for m in _req(d, 'modes', 'result')),
                       warnings=tuple(str(w) for w in _req(d, 'warnings', 'result')),
                       vehicle_frequency_source=d.get('vehicle_frequency_source'))
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ResultFormatError):
                raise
            msg = f'malformed result document: {exc}'
            raise ResultFormatError(msg) from exc

    @classmethod
    def from_json(cls, text: str) -> 'EstimationResult':
        """Parse JSON text produced by :meth:`to_json`."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            msg = f'result is not valid JSON: {exc}'
            raise ResultFormatError(msg) from exc
        return cls.from_dict(d)
