"""
Reference mode shapes and the modal assurance criterion.

* :func:`simply_supported` - ``sin(n pi x / L)`` for n = 1..n_modes (closed form; taken
  from ``bridge_sim.closed_form`` when that module provides it).
* :func:`fe_reference` - the FE modes of a ``bridge_sim`` scenario (``BeamModel.modes``),
  evaluated exactly at any chainage by the model's Hermite interpolation.
* :class:`ReferenceModes` - what :func:`modeshape_estimator.pipeline.estimate` accepts as
  ``reference``: frequencies (optional) and a function of chainage, normalised with the
  estimator's convention (``envelope.normalise_shape``: max |value| = 1, first lobe
  positive). :meth:`ReferenceModes.from_arrays` wraps tabulated shapes (e.g. a field
  survey) by linear interpolation.
* :func:`mac` ``(a.b)^2 / ((a.a)(b.b))`` (the standard MAC) and :func:`paper_mac`
  ``|a.b| / (|a| |b|)`` (seed paper Eq. 39, its square root).
"""
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .envelope import normalise_shape
from .errors import ConfigError

__all__ = ['ReferenceModes', 'fe_reference', 'mac', 'paper_mac', 'simply_supported',
           'simply_supported_reference']


def simply_supported(length_m, n_modes, x_m):
    """Shapes ``sin(n pi x / L)``, n = 1..n_modes, at chainages ``x_m``: (n_modes, len(x))."""
    x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
    try:   # prefer the project's closed-form module when it has the function
        from bridge_sim import closed_form
        fn = getattr(closed_form, 'simply_supported_shapes', None)
    except ImportError:
        fn = None
    if fn is not None:
        return np.asarray(fn(length_m, n_modes, x), dtype=np.float64).reshape(n_modes, x.size)
    n = np.arange(1, int(n_modes) + 1)[:, None]
    return np.sin(n * np.pi * x[None, :] / float(length_m))


def _vec(a, name):
    a = np.asarray(a, dtype=np.float64).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)):
        msg = f'{name} must be a non-empty finite vector (size {a.size})'
        raise ConfigError(msg)
    return a


def mac(a, b):
    """Modal assurance criterion ``(a.b)^2 / ((a.a)(b.b))`` (0 for a zero vector)."""
    a, b = _vec(a, 'a'), _vec(b, 'b')
    if a.size != b.size:
        msg = f'mac needs vectors of equal size, got {a.size} and {b.size}'
        raise ConfigError(msg)
    den = float(np.dot(a, a) * np.dot(b, b))
    return float(np.dot(a, b) ** 2 / den) if den > 0 else 0.0


def paper_mac(a, b):
    """Seed paper Eq. 39 (absolute value): ``|a.b| / (|a| |b|)`` (0 for a zero vector)."""
    a, b = _vec(a, 'a'), _vec(b, 'b')
    if a.size != b.size:
        msg = f'paper_mac needs vectors of equal size, got {a.size} and {b.size}'
        raise ConfigError(msg)
    den = float(np.linalg.norm(a) * np.linalg.norm(b))
    return float(abs(np.dot(a, b)) / den) if den > 0 else 0.0


@dataclass(frozen=True)
class ReferenceModes:
    """Reference modes: ``shape_fn(x_m) -> (n_modes, len(x_m))`` and optional frequencies."""

    shape_fn: Callable
    n_modes: int
    frequencies_hz: Optional[tuple] = None
    source: str = ''

    def shapes_at(self, x_m):
        """Return normalised shapes at ``x_m``, shape (n_modes, len(x_m))."""
        x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
        raw = np.asarray(self.shape_fn(x), dtype=np.float64).reshape(self.n_modes, x.size)
        return np.stack([normalise_shape(row)[0] for row in raw])

    def frequency_hz(self, mode):
        """Return the reference frequency of mode number ``mode`` (1-based), or None."""
        if self.frequencies_hz is None or not 1 <= mode <= len(self.frequencies_hz):
            return None
        return float(self.frequencies_hz[mode - 1])

    @classmethod
    def from_arrays(cls, positions_m, shapes, frequencies_hz=None, source='table'):
        """Tabulated shapes (n_modes, n_positions), linearly interpolated in chainage."""
        x = np.asarray(positions_m, dtype=np.float64)
        s = np.atleast_2d(np.asarray(shapes, dtype=np.float64))
        if s.shape[1] != x.size:
            msg = f'shapes have {s.shape[1]} columns but there are {x.size} positions'
            raise ConfigError(msg)
        order = np.argsort(x)
        x, s = x[order], s[:, order]

        def fn(xq):
            return np.stack([np.interp(xq, x, row) for row in s])

        freqs = None if frequencies_hz is None else tuple(float(f) for f in frequencies_hz)
        return cls(fn, s.shape[0], freqs, source)


def simply_supported_reference(length_m, n_modes, frequencies_hz=None):
    """Return a :class:`ReferenceModes` of ``sin(n pi x / L)``."""
    def fn(x):
        return simply_supported(length_m, n_modes, x)
    freqs = None if frequencies_hz is None else tuple(float(f) for f in frequencies_hz)
    return ReferenceModes(fn, int(n_modes), freqs, f'simply supported, L={length_m:g} m')


def fe_reference(scenario, n_modes=3):
    """FE modes of a ``bridge_sim`` scenario (object, name or YAML path) as ReferenceModes."""
    from bridge_sim.beam import BeamModel
    from bridge_sim.scenario import load_scenario, Scenario
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    modes = BeamModel(scenario.bridge).modes(int(n_modes))

    def fn(x):
        return np.asarray(modes.shapes_at(x)).T

    return ReferenceModes(fn, int(n_modes), tuple(float(f) for f in modes.frequencies_hz),
                          f'FE modes of scenario {scenario.name}')
