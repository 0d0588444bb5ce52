"""
Measured road profiles: elevation against chainage read from a CSV file.

The file has a header row naming the columns ``x_m`` (chainage, 0 at the bridge's entry
support, strictly increasing) and ``elevation_m`` (m, + up); further columns are
ignored. Between samples the profile is a cubic spline (not-a-knot), so that its slope
(the road's vertical velocity under a wheel, divided by speed) is continuous; beyond the
first and last sample it stays at the end values (zero slope). A measured profile is
used as it is (no fade-in): the vehicle starts in static equilibrium on it.
"""
from __future__ import annotations

import csv
import functools
from pathlib import Path

import numpy as np
import scipy.interpolate

from bridge_sim.errors import ConfigError

COLUMNS = ('x_m', 'elevation_m')


@functools.lru_cache(maxsize=16)
def _read_cached(path, mtime_ns):
    del mtime_ns  # part of the cache key only
    try:
        with open(path, newline='') as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        msg = f'roughness.profile_csv={path!r} cannot be read: {err.strerror}'
        raise ConfigError(msg) from None
    rows = [r for r in rows if r and not r[0].lstrip().startswith('#')]
    header = [h.strip() for h in rows[0]] if rows else []
    if any(c not in header for c in COLUMNS):
        msg = (f'roughness.profile_csv={path!r}: header {header!r} must name the columns '
               f'{", ".join(COLUMNS)}')
        raise ConfigError(msg)
    idx = [header.index(c) for c in COLUMNS]
    data = np.empty((len(rows) - 1, 2))
    for i, r in enumerate(rows[1:]):
        try:
            data[i] = [float(r[k]) for k in idx]
        except (ValueError, IndexError):
            msg = (f'roughness.profile_csv={path!r}: row {i + 2} {r!r} does not hold two '
                   'numbers x_m, elevation_m')
            raise ConfigError(msg) from None
    return data


def read_profile_csv(path) -> tuple:
    """
    Read and check a profile CSV.

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file.

    Returns
    -------
    x_m, elevation_m : numpy.ndarray
        Chainages (m, strictly increasing) and elevations (m), at least 2 samples.

    Raises
    ------
    ConfigError
        Missing file, missing columns, non-numeric rows, NaN/inf, fewer than 2 samples,
        chainages not strictly increasing.

    """
    path = str(Path(path))
    try:
        mtime = Path(path).stat().st_mtime_ns
    except OSError:
        msg = f'roughness.profile_csv={path!r} does not exist'
        raise ConfigError(msg) from None
    data = _read_cached(path, mtime)
    if data.shape[0] < 2:
        msg = f'roughness.profile_csv={path!r} holds {data.shape[0]} samples; need >= 2'
        raise ConfigError(msg)
    bad = ~np.isfinite(data)
    if bad.any():
        row = int(np.argmax(bad.any(axis=1)))
        msg = (f'roughness.profile_csv={path!r}: row {row + 2} holds a non-finite value '
               f'{data[row].tolist()!r}')
        raise ConfigError(msg)
    dx = np.diff(data[:, 0])
    if np.any(dx <= 0):
        row = int(np.argmax(dx <= 0))
        msg = (f'roughness.profile_csv={path!r}: x_m must increase strictly; row {row + 3} '
               f'has x_m={data[row + 1, 0]!r} after {data[row, 0]!r}')
        raise ConfigError(msg)
    return data[:, 0].copy(), data[:, 1].copy()


class MeasuredProfile:
    """
    A road profile given by samples (see the module docstring for the interpolation).

    Parameters
    ----------
    x_m, elevation_m : array_like (n,)
        Chainages (m, strictly increasing, n >= 2) and elevations (m).

    """

    def __init__(self, x_m, elevation_m) -> None:
        x = np.asarray(x_m, float)
        z = np.asarray(elevation_m, float)
        if x.ndim != 1 or x.shape != z.shape or x.size < 2 or np.any(np.diff(x) <= 0):
            msg = (f'profile needs matching 1-D samples (>= 2) with x increasing strictly; '
                   f'got shapes {x.shape}, {z.shape}')
            raise ConfigError(msg)
        self.x_m, self.elevation_samples_m = x, z
        bc = 'not-a-knot' if x.size > 3 else 'natural'
        self._spline = scipy.interpolate.CubicSpline(x, z, bc_type=bc)
        self._slope = self._spline.derivative()

    @classmethod
    def from_csv(cls, path) -> 'MeasuredProfile':
        """Return the profile of a CSV file (see :func:`read_profile_csv`)."""
        return cls(*read_profile_csv(path))

    @property
    def is_smooth(self):
        """Return False (a measured road is never treated as smooth)."""
        return False

    @property
    def rms_m(self):
        """Return the standard deviation (m) of the samples."""
        return float(np.std(self.elevation_samples_m))

    def evaluate(self, x_m) -> tuple:
        """Return ``(z_m, dz_dx)`` at chainages ``x_m`` (end values held outside)."""
        x = np.asarray(x_m, float)
        xc = np.clip(x, self.x_m[0], self.x_m[-1])
        inside = (x >= self.x_m[0]) & (x <= self.x_m[-1])
        return self._spline(xc), np.where(inside, self._slope(xc), 0.0)

    def elevation_m(self, x_m):
        """Return the elevation (m) at chainages ``x_m``."""
        return self.evaluate(x_m)[0]


def resolve_csv_path(path: str, base_dir=None) -> str:
    """
    Return ``path`` made absolute against ``base_dir`` (the scenario YAML's folder).

    Parameters
    ----------
    path : str
        The path as configured.
    base_dir : str or pathlib.Path, optional
        Folder of relative paths (default: the working directory).

    Returns
    -------
    str

    Raises
    ------
    ConfigError
        ``path`` is not a non-empty string.

    """
    if not isinstance(path, str) or not path.strip():
        msg = f'roughness.profile_csv={path!r} must be a file path'
        raise ConfigError(msg)
    p = Path(path).expanduser()
    if not p.is_absolute():
        p = Path(base_dir or '.') / p
    return str(p.resolve())


__all__ = ['COLUMNS', 'MeasuredProfile', 'read_profile_csv', 'resolve_csv_path']
