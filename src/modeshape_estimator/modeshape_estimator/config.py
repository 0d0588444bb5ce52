"""
Configuration of the estimator: :class:`EstimatorConfig`, whose fields are ROS parameters.

Fields are ``driveby_common.config.param`` (description and range); the passage cutter's
options are nested under ``passage.``. The ``method`` parameter's choices and description
come from the shape registry (:mod:`.shapes`): the single-sensor methods are the choices.
"""
from dataclasses import dataclass
from typing import Optional

from driveby_common.config import check_fields, DictConfig, nested, param

from . import shapes
from .errors import ConfigError
from .passage import PassageConfig

__all__ = ['EstimatorConfig', 'METHOD_CHOICES']

#: The ``method`` parameter's choices: the registered methods that run on one sensor
METHOD_CHOICES = shapes.names(masses=1)


@dataclass(frozen=True)
class EstimatorConfig(DictConfig):
    """Configuration of the estimator (frozen, validated once; fields are ROS parameters)."""

    error_cls = ConfigError

    bridge_length_m: float = param(30.0, 'Bridge length along the chainage, m', lo=0.001,
                                   hi=100000.0)
    modes: int = param(3, 'Number of bridge modes to identify', lo=1, hi=20)
    grid_points: int = param(21, 'Chainage grid points from 0 to L for the shapes', lo=2,
                             hi=100001)
    vehicle_frequency_hz: float = param(
        0.0, 'Vehicle (suspension) frequency kept out of the bridge peaks, Hz; 0 = identify '
        'it from the off-bridge margins', lo=0.0, hi=10000.0)
    search_bands_hz: tuple[float, ...] = param(
        (0.0,), 'Optional search band per mode, flat [lo1, hi1, lo2, hi2, ...] Hz; [0.0] = '
        'automatic peak picking', lo=0.0, hi=100000.0)
    min_frequency_hz: float = param(
        0.5, 'Lowest frequency searched for vehicle and bridge peaks, Hz', lo=0.0, hi=10000.0)
    max_frequency_hz: float = param(
        0.0, 'Highest frequency searched, Hz; 0 = 0.4 x sample rate', lo=0.0, hi=100000.0)
    min_snr: float = param(
        20.0, 'Smallest local SNR of a bridge peak (peak over the median spectrum around '
        'it, its own lobe left out)', lo=1.0, hi=1e12)
    min_relative_amplitude: float = param(
        1e-4, 'Smallest bridge peak relative to the strongest one (1e-4 = 80 dB)', lo=0.0,
        hi=1.0)
    filter_order: int = param(4, 'Butterworth order of the band-pass prototype', lo=1, hi=12)
    shift_factor: float = param(
        1.0, 'c in the half-width c n v/(2L) + d v/L: reach of the shifted lines', lo=0.0,
        hi=10.0)
    envelope_factor: float = param(
        6.0, 'd in the half-width c n v/(2L) + d v/L: envelope bandwidth in units of v/L',
        lo=0.25, hi=100.0)
    neighbour_fraction: float = param(
        0.5, 'Half-width at most this fraction of the distance to the nearest other peak',
        lo=0.05, hi=0.95)
    settle_cycles: float = param(
        2.5, 'Filter settling time in units of 1/half-width (zero padding where margins are '
        'shorter)', lo=0.0, hi=100.0)
    refine_carrier: bool = param(
        True, 'Refine each frequency from the squared analytic signal of its component')
    end_mirror: bool = param(
        True, 'Second pass with the odd mirror image of the component outside the bridge '
        '(shape through zero at supported ends); false for free or elastic ends')
    max_frequency_shift: float = param(
        0.05, 'Largest frequency drift with the vehicle position searched (fraction of the '
        'frequency); 0 = constant carrier', lo=0.0, hi=0.3)
    track_phase: bool = param(
        True, 'Follow the measured phase of each component along the bridge (other traffic '
        'shifts the frequency and the phase of the free vibration); false = carrier model '
        'only')
    amplitude_steps: bool = param(
        True, 'Fit the shapes with a modal amplitude that steps where other vehicles leave '
        'or enter the deck (steps found jointly over the modes; runs only when a mode\'s '
        'phase turns against the carrier model); false = the envelope alone')
    support_check: bool = param(
        True, 'Reject spectral peaks whose component does not vanish at the supports '
        '(forced lines) and pick the next one')
    cut_transients: bool = param(
        True, 'Cut impulsive road transients (joint bumps) and the ringing they set off out '
        'of the record before the spectrum (transients.remove_transients); false = the record '
        'as measured, as in the paper')
    decimate: bool = param(
        True, 'Process each mode at a reduced sample rate (>= 10 samples per period of the '
        'band edge; zero-phase anti-aliasing)')
    method: str = param('paper', shapes.describe(), choices=METHOD_CHOICES)
    vehicle_mass_kg: float = param(
        0.0, 'Sprung mass carrying the sensor, kg (methods other than paper; 0 = unknown)',
        lo=0.0, hi=1e7)
    vehicle_stiffness_n_m: float = param(
        0.0, 'Suspension stiffness of that mass, N/m (methods other than paper)', lo=0.0,
        hi=1e10)
    vehicle_damping_n_s_m: float = param(
        0.0, 'Suspension damping of that mass, N s/m (contact methods, damped form)', lo=0.0,
        hi=1e9)
    damping_ratio: float = param(
        0.0, 'Bridge damping ratio the trust figure assumes for the free decay over the '
        'crossing (trust.mode_trust); 0 = none assumed: only the measured decay, carrier '
        'coherence and noise floor flag a mode', lo=0.0, hi=0.5)
    passage: PassageConfig = nested(PassageConfig, 'Passage cutter options')

    def __post_init__(self):
        check_fields(self, ConfigError)
        b = self.search_bands
        if b is not None:
            if len(b) != self.modes:
                msg = (f'search_bands_hz={list(self.search_bands_hz)} gives {len(b)} band(s) '
                       f'but modes={self.modes}; give one (lo, hi) pair per mode')
                raise ConfigError(msg)
            for lo, hi in b:
                if not lo < hi:
                    msg = (f'search_bands_hz: band ({lo}, {hi}) must have lo < hi '
                           f'(values in Hz)')
                    raise ConfigError(msg)
        if self.max_frequency_hz and self.max_frequency_hz <= self.min_frequency_hz:
            msg = (f'max_frequency_hz={self.max_frequency_hz} must exceed '
                   f'min_frequency_hz={self.min_frequency_hz} (or be 0 = automatic)')
            raise ConfigError(msg)
        if shapes.get(self.method).needs_vehicle and (
                self.vehicle_mass_kg <= 0 or self.vehicle_stiffness_n_m <= 0):
            msg = (f'method={self.method!r} needs the vehicle: vehicle_mass_kg='
                   f'{self.vehicle_mass_kg} and vehicle_stiffness_n_m='
                   f'{self.vehicle_stiffness_n_m} must both be > 0')
            raise ConfigError(msg)

    @property
    def search_bands(self) -> Optional[tuple]:
        """Search bands as ((lo, hi), ...) or None for automatic picking."""
        v = self.search_bands_hz
        if len(v) < 2 or all(x == 0 for x in v):
            return None
        if len(v) % 2:
            msg = f'search_bands_hz={list(v)} must hold (lo, hi) pairs (even length)'
            raise ConfigError(msg)
        return tuple((float(v[i]), float(v[i + 1])) for i in range(0, len(v), 2))

    def check_sample_rate(self, fs_hz: float) -> None:
        """Raise ConfigError if a frequency setting is not below Nyquist of ``fs_hz``."""
        nyq = 0.5 * fs_hz
        if not fs_hz > 0:
            msg = f'sample rate {fs_hz} Hz must be > 0'
            raise ConfigError(msg)
        checks = [('max_frequency_hz', self.max_frequency_hz),
                  ('vehicle_frequency_hz', self.vehicle_frequency_hz),
                  ('min_frequency_hz', self.min_frequency_hz)]
        if self.search_bands:
            checks += [('search_bands_hz', hi) for _, hi in self.search_bands]
        for name, value in checks:
            if value and value >= nyq:
                msg = (f'{name}={value} Hz is not below the Nyquist frequency {nyq:g} Hz '
                       f'(sample rate {fs_hz:g} Hz); allowed (0, {nyq:g})')
                raise ConfigError(msg)
