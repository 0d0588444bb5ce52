"""
Typed configuration: frozen dataclasses whose fields carry their description and range.

Every algorithm and node of the project keeps its configuration in a frozen dataclass whose
fields carry their own documentation and limits. This module validates values against the
limits, builds configs from flat or nested mappings (YAML, ROS parameters), and renders the
fields as a Markdown table for the README; :mod:`driveby_ros.params` declares the same
fields as ROS parameters. It is the one place where that mapping lives.

Declaring a configuration class
-------------------------------
Build each field with :func:`param` (a scalar or a tuple) or :func:`nested` (a field that is
itself a configuration dataclass; its parameters get the prefix ``<field>.``)::

    @dataclasses.dataclass(frozen=True)
    class FilterConfig:
        order: int = param(4, 'Butterworth order', lo=1, hi=12)
        cutoff_hz: float = param(10.0, 'Cut-off frequency', lo=0.01, hi=1e4)
        mode: str = param('low', 'Filter kind', choices=('low', 'high'))
        seed: int = param(0, 'Random seed', lo=0, read_only=True)

        def __post_init__(self):
            check_fields(self, MyPackageError)    # range / type / choice checks, int -> float

Supported field types: ``bool``, ``int``, ``float``, ``str`` and tuples of one of them
(``tuple[float, ...]``; a tuple default must not be empty, because ROS infers the array
type from it). ``lo`` / ``hi`` are inclusive bounds (one of them may be omitted); ``choices``
lists the allowed values. An ``int`` is accepted for a ``float`` field and converted.

Without ROS (importable without rclpy: tests, documentation, YAML loading)
--------------------------------------------------------------------------
- :func:`param_specs` -- the flattened parameters (:class:`ParamSpec`) of a class.
- :func:`check_value` -- validate and normalise one value against its spec.
- :func:`build_config` -- build a config from a flat ``{'a.b': value}`` mapping.
- :func:`config_from_dict` / :func:`config_to_dict` -- nested dict round trip that rejects
  unknown keys (what ``from_dict`` / ``to_dict`` of a config class should call).
- :func:`check_fields` -- call from ``__post_init__``.
- :func:`markdown_table` -- the README table (name, type, default, range, description);
  from a shell: ``python -m driveby_common.config package.module:ConfigClass``.

With ROS
--------
:mod:`driveby_ros.params` declares a config class as ROS parameters (descriptors, ranges,
a set-parameters validation callback); it is the only part that needs rclpy.

Errors are raised as ``error_cls`` (default :class:`driveby_common.errors.ParameterError`, a
``ValueError``); pass your package's error class to get your own.
"""
import dataclasses
import math
import typing
from typing import Any, Mapping, NamedTuple, Optional, Sequence, Tuple, Type

from driveby_common.errors import ParameterError

_SCALARS = {bool: 'bool', int: 'int', float: 'float', str: 'str'}
ROS_TYPE_NAMES = {
    'bool': 'bool', 'int': 'integer', 'float': 'double', 'str': 'string',
    'bool[]': 'bool[]', 'int[]': 'integer[]', 'float[]': 'double[]', 'str[]': 'string[]',
}
INT64_MIN = -2 ** 63
INT64_MAX = 2 ** 63 - 1


class ParamSpec(NamedTuple):
    """One parameter of a configuration class, flattened to its ROS name."""

    name: str
    """Full ROS parameter name, nested fields joined with dots (``accelerometer.range_g``)."""
    kind: str
    """Value type: ``bool``, ``int``, ``float``, ``str`` or one of these with ``[]``."""
    default: Any
    description: str
    lo: Optional[float]
    hi: Optional[float]
    choices: Optional[tuple]
    read_only: bool


def param(default: Any, description: str, *, lo: Optional[float] = None,
          hi: Optional[float] = None, choices: Optional[Sequence[Any]] = None,
          read_only: bool = False) -> Any:
    """
    Build a dataclass field that is also a ROS parameter.

    Parameters
    ----------
    default
        Default value (bool, int, float, str, or a non-empty tuple of one of them).
    description
        One sentence shown by ``ros2 param describe`` and in the README table.
    lo, hi
        Inclusive bounds for numbers (each may be omitted).
    choices
        The allowed values, if the parameter is an enumeration.
    read_only
        Declare the ROS parameter read-only (it can only be set at start-up).

    """
    if not description:
        msg = 'param() needs a description'
        raise TypeError(msg)
    if isinstance(default, list):
        default = tuple(default)
    metadata = {'description': description, 'read_only': bool(read_only)}
    if lo is not None or hi is not None:
        metadata['range'] = (lo, hi)
    if choices is not None:
        metadata['choices'] = tuple(choices)
    return dataclasses.field(default=default, metadata=metadata)


def nested(config_cls: type, description: str = '') -> Any:
    """Build a field holding a nested configuration dataclass (parameters ``<field>.*``)."""
    if not dataclasses.is_dataclass(config_cls):
        msg = f'nested() needs a dataclass, got {config_cls!r}'
        raise TypeError(msg)
    return dataclasses.field(default_factory=config_cls,
                             metadata={'description': description, 'nested': True})


def _kind_of(hint: Any, cls: type, field_name: str) -> str:
    if hint in _SCALARS:
        return _SCALARS[hint]
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis and args[0] in _SCALARS:
        return _SCALARS[args[0]] + '[]'
    msg = (f'{cls.__name__}.{field_name}: type {hint!r} cannot be a ROS parameter; use bool, '
           'int, float, str or tuple[<one of them>, ...]')
    raise TypeError(msg)


def _is_nested(field: dataclasses.Field) -> bool:
    return bool(field.metadata.get('nested'))


def param_specs(config_cls: type, prefix: str = '') -> Tuple[ParamSpec, ...]:
    """
    Return the parameters of a configuration dataclass, nested classes flattened.

    Parameters
    ----------
    config_cls
        A dataclass whose fields were built with :func:`param` or :func:`nested`.
    prefix
        Prepended to every name (``'accelerometer.'``; a missing final dot is added).

    """
    if not dataclasses.is_dataclass(config_cls):
        msg = f'{config_cls!r} is not a dataclass'
        raise TypeError(msg)
    if prefix and not prefix.endswith('.'):
        prefix += '.'
    hints = typing.get_type_hints(config_cls)
    specs = []
    for field in dataclasses.fields(config_cls):
        if not field.init:
            continue
        name = prefix + field.name
        if _is_nested(field):
            specs.extend(param_specs(hints[field.name], name + '.'))
            continue
        if 'description' not in field.metadata:
            msg = (f'{config_cls.__name__}.{field.name} was not built with param(): it has no '
                   'description')
            raise TypeError(msg)
        kind = _kind_of(hints[field.name], config_cls, field.name)
        if kind.endswith('[]') and not field.default:
            msg = (f'{config_cls.__name__}.{field.name}: an array parameter needs a non-empty '
                   'default (ROS infers the array type from it)')
            raise TypeError(msg)
        lo, hi = field.metadata.get('range', (None, None))
        specs.append(ParamSpec(name=name, kind=kind, default=field.default,
                               description=field.metadata['description'], lo=lo, hi=hi,
                               choices=field.metadata.get('choices'),
                               read_only=field.metadata.get('read_only', False)))
    return tuple(specs)


def range_text(spec: ParamSpec) -> str:
    if spec.choices is not None:
        return 'one of ' + ', '.join(repr(c) for c in spec.choices)
    if spec.lo is None and spec.hi is None:
        return 'any'
    lo = '-inf' if spec.lo is None else repr(spec.lo)
    hi = 'inf' if spec.hi is None else repr(spec.hi)
    return f'[{lo}, {hi}]'


def _scalar(spec: ParamSpec, kind: str, value: Any, shown: Any,
            error_cls: Type[Exception]) -> Any:
    def bad_type():
        expected = ROS_TYPE_NAMES[spec.kind]
        msg = (f'parameter {spec.name!r}: value {shown!r} ({type(value).__name__}) is not of '
               f'type {expected}')
        return error_cls(msg)

    is_bool = isinstance(value, bool) or type(value).__name__ in ('bool', 'bool_')
    if kind == 'bool':
        if not is_bool:
            raise bad_type()
        return bool(value)
    if kind == 'str':
        if not isinstance(value, str):
            raise bad_type()
        return value
    if is_bool or isinstance(value, (str, bytes)):
        raise bad_type()
    if kind == 'int':
        if not hasattr(value, '__index__'):
            raise bad_type()
        return int(value)
    if not hasattr(value, '__float__'):
        raise bad_type()
    value = float(value)
    if math.isnan(value):
        msg = f'parameter {spec.name!r}: value nan is not a number; allowed {range_text(spec)}'
        raise error_cls(msg)
    return value


def check_value(spec: ParamSpec, value: Any, *,
                error_cls: Type[Exception] = ParameterError) -> Any:
    """
    Validate one value against its spec and return it normalised.

    Normalised means: ``int`` -> ``float`` for a float parameter, numpy scalars -> Python
    scalars, any sequence -> ``tuple``. Raises ``error_cls`` naming the parameter, the value
    and the allowed type, range or choices.
    """
    if spec.kind.endswith('[]'):
        if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
            msg = (f'parameter {spec.name!r}: value {value!r} is not of type '
                   f'{ROS_TYPE_NAMES[spec.kind]}')
            raise error_cls(msg)
        items = tuple(_scalar(spec, spec.kind[:-2], v, value, error_cls) for v in value)
    else:
        items = (_scalar(spec, spec.kind, value, value, error_cls),)
    for item in items:
        if spec.choices is not None and item not in spec.choices:
            msg = (f'parameter {spec.name!r}: value {value!r} is not allowed; allowed '
                   f'{range_text(spec)}')
            raise error_cls(msg)
        if spec.kind in ('int', 'float', 'int[]', 'float[]'):
            if (spec.lo is not None and item < spec.lo) or (spec.hi is not None
                                                            and item > spec.hi):
                msg = (f'parameter {spec.name!r}: value {value!r} is out of range; allowed '
                       f'{range_text(spec)}')
                raise error_cls(msg)
    return items if spec.kind.endswith('[]') else items[0]


def check_fields(config: Any, error_cls: Type[Exception] = ParameterError) -> None:
    """
    Validate the fields of a (frozen) config instance in place; call from ``__post_init__``.

    Checks every :func:`param` field against its type, range and choices and stores the
    normalised value (e.g. ``1000`` -> ``1000.0``); nested fields must hold an instance of
    their class (which validated itself).
    """
    cls = type(config)
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        if not field.init:
            continue
        value = getattr(config, field.name)
        if _is_nested(field):
            if not isinstance(value, hints[field.name]):
                msg = (f'{cls.__name__}.{field.name} must be a {hints[field.name].__name__}, '
                       f'got {value!r}')
                raise error_cls(msg)
            continue
        spec = _field_spec(cls, field, hints)
        object.__setattr__(config, field.name, check_value(spec, value, error_cls=error_cls))


def _field_spec(cls: type, field: dataclasses.Field, hints: Mapping[str, Any]) -> ParamSpec:
    lo, hi = field.metadata.get('range', (None, None))
    return ParamSpec(name=field.name, kind=_kind_of(hints[field.name], cls, field.name),
                     default=field.default, description=field.metadata.get('description', ''),
                     lo=lo, hi=hi, choices=field.metadata.get('choices'),
                     read_only=field.metadata.get('read_only', False))


def build_config(config_cls: type, values: Mapping[str, Any], prefix: str = '', *,
                 error_cls: Type[Exception] = ParameterError) -> Any:
    """
    Build and validate a config from flat parameter values.

    Parameters
    ----------
    config_cls
        The configuration dataclass.
    values
        ``{full parameter name: value}``; missing names take the field default, names that
        do not belong to the class (under ``prefix``) are ignored.
    prefix
        The prefix the names were declared with.
    error_cls
        Exception class raised for a bad value.

    """
    if prefix and not prefix.endswith('.'):
        prefix += '.'
    specs = {s.name: s for s in param_specs(config_cls, prefix)}
    checked = {name: check_value(specs[name], v, error_cls=error_cls)
               for name, v in values.items() if name in specs}
    return _build(config_cls, checked, prefix)


def _build(config_cls: type, checked: Mapping[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(config_cls)
    kwargs = {}
    for field in dataclasses.fields(config_cls):
        if not field.init:
            continue
        name = prefix + field.name
        if _is_nested(field):
            kwargs[field.name] = _build(hints[field.name], checked, name + '.')
        elif name in checked:
            kwargs[field.name] = checked[name]
    return config_cls(**kwargs)


def config_from_dict(config_cls: type, data: Mapping[str, Any], *,
                     error_cls: Type[Exception] = ParameterError) -> Any:
    """
    Build a config from a nested dict (YAML), rejecting unknown keys.

    Nested configs are given as dicts (or instances). The error names the unknown key, its
    value and the keys the class accepts.
    """
    if not isinstance(data, Mapping):
        msg = f'{config_cls.__name__} needs a mapping, got {data!r}'
        raise error_cls(msg)
    hints = typing.get_type_hints(config_cls)
    fields = {f.name: f for f in dataclasses.fields(config_cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        if key not in fields:
            msg = (f'{config_cls.__name__}: unknown key {key!r} (value {value!r}); allowed: '
                   f'{", ".join(sorted(fields))}')
            raise error_cls(msg)
        if _is_nested(fields[key]) and isinstance(value, Mapping):
            value = config_from_dict(hints[key], value, error_cls=error_cls)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    return config_cls(**kwargs)


def config_to_dict(config: Any) -> dict:
    """Return a config as a nested dict of plain values (tuples as lists), YAML-ready."""
    out = {}
    for field in dataclasses.fields(config):
        if not field.init:
            continue
        value = getattr(config, field.name)
        if _is_nested(field):
            value = config_to_dict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[field.name] = value
    return out


def _default_text(spec: ParamSpec) -> str:
    if spec.kind.endswith('[]'):
        return '[' + ', '.join(_default_text(spec._replace(kind=spec.kind[:-2], default=v))
                               for v in spec.default) + ']'
    if spec.kind == 'bool':
        return 'true' if spec.default else 'false'
    if spec.kind == 'str':
        return repr(spec.default)
    return repr(spec.default)


class DictConfig:
    """
    Mixin of the frozen config dataclasses: ``from_dict`` and ``to_dict``.

    A subclass names its package's configuration error in the class attribute
    ``error_cls`` (not a dataclass field: it has no annotation).
    """

    error_cls = ValueError

    @classmethod
    def from_dict(cls, data):
        """Build from a (nested) mapping, e.g. YAML; unknown keys are rejected by name."""
        return config_from_dict(cls, data, error_cls=cls.error_cls)

    def to_dict(self):
        """Return a nested dict of plain values; ``from_dict`` of it gives an equal config."""
        return config_to_dict(self)


def markdown_table(config_cls: type, prefix: str = '') -> str:
    """
    Render the parameters of a config class as a Markdown table.

    Columns: parameter, type (ROS name), default, range (or choices), description; a
    read-only parameter says so in its description. Ends with a newline.
    """
    lines = ['| parameter | type | default | range | description |',
             '|---|---|---|---|---|']
    for spec in param_specs(config_cls, prefix):
        description = spec.description.replace('|', '\\|')
        if spec.read_only:
            description += ' (read-only)'
        lines.append(f'| `{spec.name}` | {ROS_TYPE_NAMES[spec.kind]} | '
                     f'`{_default_text(spec)}` | {range_text(spec)} | {description} |')
    return '\n'.join(lines) + '\n'


def load_class(path: str) -> type:
    """Return the class named by ``'package.module:ClassName'``."""
    import importlib

    module_name, _, class_name = path.partition(':')
    if not class_name:
        msg = f'{path!r} must look like package.module:ClassName'
        raise ValueError(msg)
    return getattr(importlib.import_module(module_name), class_name)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Print the Markdown parameter table of each ``module:Class`` given."""
    import argparse

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('classes', nargs='+', metavar='module:Class')
    parser.add_argument('--prefix', default='', help='parameter name prefix')
    args = parser.parse_args(argv)
    print('\n'.join(markdown_table(load_class(c), args.prefix) for c in args.classes), end='')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
