"""Errors raised by bridge_sim: one base class, one subclass per kind of fault."""
from driveby_common.errors import DrivebyError


class BridgeSimError(DrivebyError):
    """Base class of every error raised by the bridge_sim package."""


class ConfigError(BridgeSimError, ValueError):
    """A configuration holds a value outside its allowed range, a bad type or an unknown key."""


class ScenarioError(ConfigError):
    """A named scenario or scenario file cannot be found, parsed or validated."""


class ModelError(BridgeSimError):
    """A structural model is ill-posed (e.g. the supports leave a rigid-body motion free)."""


class SimulationError(BridgeSimError):
    """The coupled time integration received inconsistent inputs."""


def check_keys(where, data, allowed, required=()):
    """
    Raise :class:`ConfigError` unless ``data`` is a mapping with only ``allowed`` keys.

    Parameters
    ----------
    where : str
        Name of the section, used in the message (e.g. ``'bridge'``).
    data : object
        The mapping to check.
    allowed, required : iterable of str
        Keys that may appear, and keys that must appear.

    """
    if not isinstance(data, dict):
        msg = f'{where} must be a mapping, got {type(data).__name__}: {data!r}'
        raise ConfigError(msg)
    allowed = tuple(allowed)
    for key in data:
        if key not in allowed:
            msg = (f'unknown key {where}.{key} (value {data[key]!r}); '
                   f'allowed keys: {", ".join(allowed)}')
            raise ConfigError(msg)
    for key in required:
        if key not in data:
            msg = f'missing key {where}.{key}'
            raise ConfigError(msg)


def check_number(name, value, *, low=None, high=None, low_open=False, high_open=False,
                 integer=False):
    """
    Return ``value`` as float (or int) after checking type, finiteness and range.

    The message names ``name``, the value and the allowed range.
    """
    import math
    if isinstance(value, str):  # YAML 1.1 reads '27.5e9' (no dot in the mantissa) as text
        try:
            value = float(value)
        except ValueError:
            pass
    ok_type = isinstance(value, (int, float)) and not isinstance(value, bool)
    if integer:
        ok_type = ok_type and float(value).is_integer()
    if not ok_type or not math.isfinite(float(value)):
        kind = 'an integer' if integer else 'a finite number'
        msg = f'{name}={value!r} must be {kind}'
        raise ConfigError(msg)
    v = int(value) if integer else float(value)
    bad = ((low is not None and (v < low or (low_open and v == low)))
           or (high is not None and (v > high or (high_open and v == high))))
    if bad:
        lo = '-inf' if low is None else f'{low:g}'
        hi = 'inf' if high is None else f'{high:g}'
        lb = '(' if low_open or low is None else '['
        hb = ')' if high_open or high is None else ']'
        msg = f'{name}={value!r} is outside the allowed range {lb}{lo}, {hi}{hb}'
        raise ConfigError(msg)
    return v
