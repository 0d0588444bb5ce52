"""
Typed ROS 2 parameters from the frozen configuration dataclasses of :mod:`driveby_common.config`.

:func:`declare_config` declares every field of a config class as a parameter with a
``ParameterDescriptor`` (description, range or choices, read-only) and returns the validated
config; :func:`watch_config` rejects a ``set_parameters`` request that would make the config
invalid (the reason names the parameter, the value and the allowed range) and reports the
accepted ones; :func:`read_config` rebuilds the config from the node's current values.
"""
import math
from typing import Any, Callable, Optional, Type

from driveby_common.config import (INT64_MAX, INT64_MIN, range_text, ROS_TYPE_NAMES,
                                   build_config, param_specs, ParamSpec)
from driveby_common.errors import ParameterError


def _descriptor(spec: ParamSpec):
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.choices is not None:
        descriptor.additional_constraints = range_text(spec)
    elif spec.lo is not None or spec.hi is not None:
        if spec.kind == 'float':
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if spec.lo is None else float(spec.lo),
                to_value=math.inf if spec.hi is None else float(spec.hi), step=0.0)]
        elif spec.kind == 'int':
            descriptor.integer_range = [IntegerRange(
                from_value=INT64_MIN if spec.lo is None else int(spec.lo),
                to_value=INT64_MAX if spec.hi is None else int(spec.hi), step=0)]
        else:
            descriptor.additional_constraints = f'each element in {range_text(spec)}'
    return descriptor


def _ros_default(spec: ParamSpec) -> Any:
    if spec.kind.endswith('[]'):
        return list(spec.default)
    if spec.kind == 'float':
        return float(spec.default)
    return spec.default


def _plain(value: Any) -> Any:
    if hasattr(value, 'tolist') and not isinstance(value, (str, bytes)):
        return value.tolist()
    return value


def declare_config(node, config_cls: type, prefix: str = '', *,
                   error_cls: Type[Exception] = ParameterError) -> Any:
    """
    Declare the parameters of ``config_cls`` on ``node`` and return the validated config.

    Each parameter is statically typed from its default, with a descriptor carrying the
    description, the range (``FloatingPointRange`` / ``IntegerRange``) or the choices, and
    ``read_only``. Values come from the node's parameter overrides (``--params-file``,
    ``parameter_overrides=``). A bad override raises ``error_cls`` naming the parameter, the
    value and the allowed range (or the expected type, e.g. ``1000`` given for a double:
    write ``1000.0``).
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    specs = param_specs(config_cls, prefix)
    values = {}
    for spec in specs:
        try:
            declared = node.declare_parameter(spec.name, _ros_default(spec), _descriptor(spec))
        except InvalidParameterTypeException as exc:
            msg = (f'parameter {spec.name!r}: {exc}; expected a '
                   f'{ROS_TYPE_NAMES[spec.kind]} (write 1000.0, not 1000, for a double)')
            raise error_cls(msg) from exc
        except InvalidParameterValueException as exc:
            msg = f'parameter {spec.name!r}: {exc}; allowed {range_text(spec)}'
            raise error_cls(msg) from exc
        values[spec.name] = _plain(declared.value)
    return build_config(config_cls, values, prefix, error_cls=error_cls)


def read_config(node, config_cls: type, prefix: str = '', *,
                error_cls: Type[Exception] = ParameterError) -> Any:
    """Return the config built from the node's current values of the declared parameters."""
    values = {spec.name: _plain(node.get_parameter(spec.name).value)
              for spec in param_specs(config_cls, prefix)}
    return build_config(config_cls, values, prefix, error_cls=error_cls)


def watch_config(node, config_cls: type, on_change: Callable[[Any], None], prefix: str = '',
                 *, error_cls: Type[Exception] = ParameterError,
                 check: Optional[Callable[[Any], None]] = None):
    """
    Validate run-time parameter changes of ``config_cls`` and report accepted ones.

    Installs an ``add_on_set_parameters_callback`` that builds the would-be config from the
    current values plus the request; if that fails (range, type, choice, or a cross-field
    check in ``__post_init__``) the request is rejected with
    ``SetParametersResult(successful=False, reason=<the error message>)``. After a successful
    change (``add_post_set_parameters_callback``) ``on_change(new_config)`` is called. Call it
    after :func:`declare_config`. ``check(new_config)``, if given, may raise ``ValueError`` to
    reject a config that is valid on its own but not for the node's state (its message is the
    reason). Returns the two callbacks ``(on_set, post_set)``.
    """
    from rcl_interfaces.msg import SetParametersResult

    names = {spec.name for spec in param_specs(config_cls, prefix)}

    def validate(parameters):
        relevant = [p for p in parameters if p.name in names]
        if not relevant:
            return SetParametersResult(successful=True)
        values = {name: _plain(node.get_parameter(name).value) for name in names}
        values.update({p.name: _plain(p.value) for p in relevant})
        try:
            config = build_config(config_cls, values, prefix, error_cls=error_cls)
            if check is not None:
                check(config)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def apply(parameters):
        if any(p.name in names for p in parameters):
            on_change(read_config(node, config_cls, prefix, error_cls=error_cls))

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(apply)
    return validate, apply
