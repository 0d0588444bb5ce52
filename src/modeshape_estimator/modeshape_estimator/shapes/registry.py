"""
The registry of shape methods: the one list the estimator, its parameter and the CLIs read.

A shape method is a callable ``fn(request: ShapeRequest) -> RawShapes`` registered under a
name with :func:`register`. The front door (:func:`modeshape_estimator.pipeline.estimate`,
``EstimatorConfig.method``) dispatches by that name; the parameter's choices and its
description are built from the registered entries (:func:`names`, :func:`describe`), so
adding a method is one new module under :mod:`modeshape_estimator.shapes` and one import
line in its ``__init__``.

The callables know nothing of the pipeline: what they need of the paper's baseline (its
result on the body acceleration, or its envelope run on another signal) reaches them as
``request.baseline``, a function the caller supplies. This keeps the module graph free of
cycles: shapes below the configuration, the configuration below the pipeline.
"""
from __future__ import annotations

from typing import Callable, NamedTuple, Optional, Sequence, Union

import numpy as np

from ..envelope import normalise_shape
from ..errors import ConfigError

__all__ = ['ModeShapes', 'RawShapes', 'ShapeMethod', 'ShapeRequest', 'describe', 'get',
           'names', 'register', 'run']


class ShapeRequest(NamedTuple):
    """
    What a shape method gets: one passage, the coarse frequencies and the chainages.

    Attributes
    ----------
    method : str
        Name of the method asked for (for messages).
    passage : passage.Passage
        The passage (``accel_m_s2`` / ``chainage_m`` (N,) or (N, a) for ``a`` sprung masses
        on one wheel path, column 0 first on the bridge).
    vehicle : VehicleParams or None
        The instrumented sprung mass (None for methods that do not need it).
    frequencies_hz : tuple of float
        Coarse bridge frequencies, Hz, one per mode, ascending.
    positions_m : ndarray
        Chainages of the shape samples, m.
    mode_numbers : tuple of int or None
        Half-waves of each mode over the crossing; None: 1..M (the corrections then take
        the baseline's own numbering).
    zeta : float or None
        Bridge damping ratio for the force model (None: fitted).
    band_factor : float or None
        Regression band width in units of the pass-band rule's (None: the default).
    start_shapes : sequence of callable or None
        Extra starting shapes of the force model, one ``x_m -> shape`` per mode.
    baseline : callable
        ``baseline(accel_m_s2=None, *, max_hz=None) -> EstimationResult``: the paper's
        pipeline on the body acceleration (None, automatic peak picking as a user gets it)
        or on the given samples (search bands around ``frequencies_hz``).

    """

    method: str
    passage: object
    vehicle: object
    frequencies_hz: tuple
    positions_m: np.ndarray
    mode_numbers: Optional[tuple]
    zeta: Optional[float]
    band_factor: Optional[float]
    start_shapes: Optional[Sequence[Callable]]
    baseline: Callable

    def numbers(self) -> list:
        """Return the mode numbers, 1..M by default."""
        if self.mode_numbers is not None:
            return list(self.mode_numbers)
        return list(range(1, len(self.frequencies_hz) + 1))


class RawShapes(NamedTuple):
    """A method's answer before normalisation: per mode frequency, shape and envelope."""

    frequencies_hz: list
    shapes: list            # (P,) signed, any scale
    amplitudes: list        # (P,) raw |component| (m/s^2 of the demodulated signal)


class ModeShapes(NamedTuple):
    """Signed shapes (rows: modes) at ``positions_m``, ``max |value| = 1``."""

    method: str
    positions_m: np.ndarray
    frequencies_hz: np.ndarray
    shapes: np.ndarray          # (M, P), signed, normalised
    amplitudes: np.ndarray      # (M, P), raw |component| (m/s^2 of the demodulated signal)


class ShapeMethod(NamedTuple):
    """A registered shape method."""

    name: str
    fn: Callable[[ShapeRequest], RawShapes]
    summary: str            # short text for the ``method`` parameter's description
    description: str        # one line, named in the result's warnings
    needs_vehicle: bool     # needs the sprung mass (mass, stiffness, damping)
    masses: int             # sprung masses on one wheel path it needs (1, or 2: offline)


_REGISTRY: dict = {}


def register(name: str, *, summary: str, description: str, needs_vehicle: bool = True,
             masses: int = 1) -> Callable:
    """
    Return a decorator that registers ``fn`` as the shape method ``name``.

    Parameters
    ----------
    name : str
        Key of the method (the ``method`` parameter's value).
    summary : str
        A few words for the parameter's description.
    description : str
        One line, named in the result's warnings when the method's shapes are used.
    needs_vehicle : bool
        The method needs the instrumented sprung mass.
    masses : int
        Sprung masses it needs on one wheel path (2: offline only, not a live choice).

    Returns
    -------
    callable
        The decorator; it returns ``fn`` unchanged.

    Raises
    ------
    ConfigError
        If ``name`` is registered already or ``masses`` is not 1 or 2.

    """
    if name in _REGISTRY:
        msg = f'shape method {name!r} is registered already'
        raise ConfigError(msg)
    if masses not in (1, 2):
        msg = f'shape method {name!r}: masses={masses} must be 1 or 2'
        raise ConfigError(msg)

    def add(fn: Callable[[ShapeRequest], RawShapes]) -> Callable:
        _REGISTRY[name] = ShapeMethod(name, fn, summary, description, bool(needs_vehicle),
                                      int(masses))
        return fn
    return add


def get(name: Union[str, 'ShapeMethod']) -> ShapeMethod:
    """
    Return the registered method ``name`` (a :class:`ShapeMethod` is returned as it is).

    Raises
    ------
    ConfigError
        If no method of that name is registered.

    """
    if isinstance(name, ShapeMethod):
        return name
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        msg = f'method={name!r} is not one of {", ".join(_REGISTRY)}'
        raise ConfigError(msg) from None


def names(*, masses: Optional[int] = None) -> tuple:
    """Names of the registered methods in registration order (only those of ``masses``)."""
    return tuple(k for k, m in _REGISTRY.items() if masses is None or m.masses == masses)


def describe() -> str:
    """Return the ``method`` parameter's description, built from the registered methods."""
    live = ', '.join(f'{m.name} ({m.summary})' for m in _REGISTRY.values() if m.masses == 1)
    text = f'Shape estimation method: {live}'
    offline = names(masses=2)
    if offline:
        text += (f'; {", ".join(offline)} need two sprung masses and run offline only (see '
                 f'modeshape_estimator.shapes)')
    return text


def run(method: Union[str, ShapeMethod], req: ShapeRequest) -> ModeShapes:
    """
    Run the registered ``method`` on ``req``; shapes normalised (``max |value| = 1``).

    Raises
    ------
    ConfigError
        If ``method`` is not registered.

    """
    spec = get(method)
    raw = spec.fn(req)
    norm = np.array([normalise_shape(s)[0] for s in raw.shapes])
    return ModeShapes(spec.name, np.asarray(req.positions_m), np.array(raw.frequencies_hz),
                      norm, np.array(raw.amplitudes))
