"""
Road roughness per ISO 8608, synthesised as a seeded sum of cosines.

The displacement PSD (one-sided, in spatial frequency ``n`` cycles/m) of class k
(A = 0, B = 1, ..., H = 7) is ``G_d(n) = G_d(n0) (n / n0)^-w`` with
``G_d(n0) = 16e-6 * 4^k`` m^3, ``n0 = 0.1`` cycles/m and waviness ``w = 2``.
The profile is

    z(x) = sum_i a_i cos(2 pi n_i (x - x0) + phi_i),  a_i = sqrt(2 G_d(n_i) dn),

with ``n_i = i dn`` on a uniform grid inside the band ``[n_min, n_max]`` (default
0.01-10 cycles/m: 100 m to 0.1 m wavelength), ``dn = 1 / period`` and phases ``phi_i``
uniform in [0, 2 pi) from ``np.random.default_rng``. The period is at least
``1 / n_min`` and at least the requested length, so the profile does not repeat over a
run. For speed the profile and its slope are tabulated once by inverse FFT on a grid of
``1 / (64 n_max)`` spacing and evaluated by cubic Hermite interpolation (error below
1e-7 of the profile's rms); :meth:`RoadProfile.elevation_exact_m` evaluates the sum
directly.

An optional fade-in (``ramp_start_m``, ``ramp_m``) multiplies the profile by a raised
cosine from 0 to 1, so that a vehicle starting at rest in static equilibrium on the
approach meets the roughness gradually. A measured profile (``profile_csv``, see
:mod:`bridge_sim.measured_profile`) takes the place of the ISO one when configured.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from bridge_sim.errors import check_keys, check_number, ConfigError
from bridge_sim.measured_profile import MeasuredProfile, read_profile_csv, resolve_csv_path

ROAD_CLASSES = ('none', 'A', 'B', 'C', 'D', 'E', 'F', 'G', 'H')
N0_CYCLES_M = 0.1
WAVINESS = 2.0
DEFAULT_BAND_CYCLES_M = (0.01, 10.0)


def psd_level_m3(road_class):
    """Return ``G_d(n0)`` (m^3) of an ISO 8608 class ``'A'``..``'H'`` (0 for ``'none'``)."""
    road_class = normalise_class(road_class)
    if road_class == 'none':
        return 0.0
    return 16e-6 * 4.0 ** (ROAD_CLASSES.index(road_class) - 1)


def psd_m3(n_cycles_m, road_class, waviness=WAVINESS):
    """Return ISO 8608 ``G_d(n)`` (m^3) at spatial frequencies ``n_cycles_m`` (cycles/m)."""
    n = np.asarray(n_cycles_m, float)
    return psd_level_m3(road_class) * (n / N0_CYCLES_M) ** (-waviness)


def normalise_class(road_class):
    """Return the canonical class name (``'none'`` or an upper-case letter A-H)."""
    if road_class is None or road_class is False:
        return 'none'
    if isinstance(road_class, str):
        c = road_class.strip()
        c = 'none' if c.lower() in ('none', 'smooth', '') else c.upper()
        if c in ROAD_CLASSES:
            return c
    msg = f'roughness class {road_class!r} must be one of {", ".join(ROAD_CLASSES)}'
    raise ConfigError(msg)


@dataclass(frozen=True)
class RoughnessConfig:
    """
    Road roughness of a scenario: ISO class, spatial band and fade-in length, or a file.

    ``band_cycles_m`` is ``(n_min, n_max)`` in cycles/m. ``ramp_m`` (m) is the length over
    which the roughness fades in from the start of the run (clipped to the approach).
    ``profile_csv`` (absolute path, see :mod:`bridge_sim.measured_profile`) replaces the
    ISO profile by a measured one (then ``road_class`` must be ``'none'``).
    """

    road_class: str = 'none'
    band_cycles_m: tuple = DEFAULT_BAND_CYCLES_M
    ramp_m: float = 10.0
    profile_csv: str | None = None

    def __post_init__(self):
        object.__setattr__(self, 'road_class', normalise_class(self.road_class))
        band = self.band_cycles_m
        if not isinstance(band, (list, tuple)) or len(band) != 2:
            msg = f'roughness.band_cycles_m={band!r} must be a pair (n_min, n_max) in cycles/m'
            raise ConfigError(msg)
        lo = check_number('roughness.band_cycles_m[0]', band[0], low=0.0, low_open=True)
        hi = check_number('roughness.band_cycles_m[1]', band[1], low=lo, low_open=True,
                          high=1000.0)
        object.__setattr__(self, 'band_cycles_m', (lo, hi))
        object.__setattr__(self, 'ramp_m', check_number('roughness.ramp_m', self.ramp_m,
                                                        low=0.0))
        if self.profile_csv is not None:
            if self.road_class != 'none':
                msg = (f'roughness.profile_csv={self.profile_csv!r} and road_class='
                       f'{self.road_class!r}: give one of them')
                raise ConfigError(msg)
            path = resolve_csv_path(self.profile_csv)
            read_profile_csv(path)
            object.__setattr__(self, 'profile_csv', path)

    @classmethod
    def from_dict(cls, d, base_dir=None):
        """
        Build from a mapping (keys as the fields; or a class name or None).

        A relative ``profile_csv`` resolves against ``base_dir`` (default: the working
        directory).
        """
        if d is None or isinstance(d, str):
            return cls(road_class=d)
        check_keys('roughness', d, ('road_class', 'band_cycles_m', 'ramp_m', 'profile_csv'))
        d = dict(d)
        if isinstance(d.get('band_cycles_m'), list):
            d['band_cycles_m'] = tuple(d['band_cycles_m'])
        if d.get('profile_csv') is not None:
            d['profile_csv'] = resolve_csv_path(d['profile_csv'], base_dir)
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        out = {'road_class': self.road_class, 'band_cycles_m': list(self.band_cycles_m),
               'ramp_m': self.ramp_m}
        if self.profile_csv is not None:
            out['profile_csv'] = self.profile_csv
        return out

    def profile(self, *, seed, start_m, min_length_m, ramp_m):
        """
        Return the road profile of this configuration.

        Parameters
        ----------
        seed : int or numpy.random.Generator
            Phases of an ISO profile.
        start_m : float
            Start of the run (phase reference and start of the fade-in).
        min_length_m : float
            The ISO profile does not repeat over this length from ``start_m``.
        ramp_m : float
            Fade-in length (m) of an ISO profile.

        Returns
        -------
        RoadProfile or MeasuredProfile

        """
        if self.profile_csv is not None:
            return MeasuredProfile.from_csv(self.profile_csv)
        return RoadProfile(self.road_class, seed=seed, band_cycles_m=self.band_cycles_m,
                           start_m=start_m, min_length_m=min_length_m,
                           ramp_start_m=start_m, ramp_m=ramp_m)


class RoadProfile:
    """
    A seeded ISO 8608 road profile, the same function of chainage for every wheel.

    Parameters
    ----------
    road_class : str
        ``'none'`` (smooth) or ``'A'``..``'H'``.
    seed : int or numpy.random.Generator
        Source of the random phases.
    band_cycles_m : (float, float)
        Spatial band ``(n_min, n_max)`` in cycles/m.
    start_m : float
        Chainage ``x0`` of phase reference (the start of the run).
    min_length_m : float
        The profile does not repeat over at least this length from ``start_m``.
    ramp_start_m, ramp_m : float
        Raised-cosine fade-in from 0 at ``ramp_start_m`` to 1 at ``ramp_start_m + ramp_m``
        (no fade-in when ``ramp_m`` is 0); zero before ``ramp_start_m``.

    """

    def __init__(self, road_class='A', *, seed=0, band_cycles_m=DEFAULT_BAND_CYCLES_M,
                 start_m=0.0, min_length_m=0.0, ramp_start_m=None, ramp_m=0.0,
                 waviness=WAVINESS):
        cfg = RoughnessConfig(road_class, tuple(band_cycles_m), ramp_m)
        self.road_class = cfg.road_class
        self.band_cycles_m = cfg.band_cycles_m
        self.start_m = float(start_m)
        self.ramp_start_m = self.start_m if ramp_start_m is None else float(ramp_start_m)
        self.ramp_m = cfg.ramp_m
        self.waviness = float(waviness)
        n_min, n_max = self.band_cycles_m
        self.dx_m = 1.0 / (64.0 * n_max)
        need = max(1.0 / n_min, float(min_length_m), 1.0)
        self.n_grid = 1 << int(math.ceil(math.log2(need / self.dx_m)))
        self.period_m = self.n_grid * self.dx_m
        self.dn_cycles_m = 1.0 / self.period_m
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        if self.road_class == 'none':
            idx = np.zeros(0, np.int64)
        else:
            idx = np.arange(math.ceil(n_min * self.period_m - 1e-9),
                            math.floor(n_max * self.period_m + 1e-9) + 1)
        self._index = idx
        self.wavenumbers_cycles_m = idx * self.dn_cycles_m
        self.amplitudes_m = np.sqrt(2.0 * psd_m3(self.wavenumbers_cycles_m, self.road_class,
                                                 self.waviness) * self.dn_cycles_m)
        self.phases_rad = rng.uniform(0.0, 2.0 * np.pi, idx.size)
        self._z = None
        self._dz = None

    @property
    def is_smooth(self):
        """Return True for a smooth road (class ``'none'``)."""
        return self._index.size == 0

    @property
    def rms_m(self):
        """Return the standard deviation (m) of the un-ramped profile."""
        return float(np.sqrt(0.5 * np.sum(self.amplitudes_m ** 2)))

    def _tables(self):
        if self._z is None:
            n = self.n_grid
            c = np.zeros(n // 2 + 1, complex)
            c[self._index] = 0.5 * n * self.amplitudes_m * np.exp(1j * self.phases_rad)
            self._z = np.fft.irfft(c, n=n)
            self._dz = np.fft.irfft(c * (2j * np.pi * np.arange(c.size) * self.dn_cycles_m), n=n)
        return self._z, self._dz

    def _ramp(self, x):
        if self.ramp_m <= 0.0:
            w = (x >= self.ramp_start_m).astype(float)
            return w, np.zeros_like(x)
        s = np.clip((x - self.ramp_start_m) / self.ramp_m, 0.0, 1.0)
        w = 0.5 * (1.0 - np.cos(np.pi * s))
        inside = (s > 0.0) & (s < 1.0)
        dw = np.where(inside, 0.5 * np.pi / self.ramp_m * np.sin(np.pi * s), 0.0)
        return w, dw

    def evaluate(self, x_m):
        """Return ``(z_m, dz_dx)``: elevation (m) and slope at chainages ``x_m`` (tabulated)."""
        x = np.asarray(x_m, float)
        if self.is_smooth:
            return np.zeros_like(x), np.zeros_like(x)
        z_tab, dz_tab = self._tables()
        s = (x - self.start_m) / self.dx_m
        j = np.floor(s)
        t = s - j
        j0 = np.mod(j.astype(np.int64), self.n_grid)
        j1 = np.mod(j0 + 1, self.n_grid)
        t2 = t * t
        t3 = t2 * t
        h00 = 2 * t3 - 3 * t2 + 1
        h10 = t3 - 2 * t2 + t
        h01 = -2 * t3 + 3 * t2
        h11 = t3 - t2
        dx = self.dx_m
        z = h00 * z_tab[j0] + h10 * dx * dz_tab[j0] + h01 * z_tab[j1] + h11 * dx * dz_tab[j1]
        dz = ((6 * t2 - 6 * t) * (z_tab[j0] - z_tab[j1]) / dx
              + (3 * t2 - 4 * t + 1) * dz_tab[j0] + (3 * t2 - 2 * t) * dz_tab[j1])
        w, dw = self._ramp(x)
        return w * z, w * dz + dw * z

    def elevation_m(self, x_m):
        """Return the elevation (m, positive up) at chainages ``x_m`` (tabulated)."""
        return self.evaluate(x_m)[0]

    def slope(self, x_m):
        """Return dz/dx at chainages ``x_m`` (tabulated)."""
        return self.evaluate(x_m)[1]

    def elevation_exact_m(self, x_m, *, ramp=True):
        """Return the elevation by direct summation of the cosines (slow; for checks)."""
        x = np.asarray(x_m, float)
        flat = x.ravel()
        out = np.zeros(flat.size)
        for i in range(0, flat.size, 4096):
            xs = flat[i:i + 4096, None] - self.start_m
            arg = 2 * np.pi * self.wavenumbers_cycles_m[None, :] * xs + self.phases_rad
            out[i:i + 4096] = np.cos(arg) @ self.amplitudes_m
        out = out.reshape(x.shape)
        if ramp:
            out = out * self._ramp(x)[0]
        return out
