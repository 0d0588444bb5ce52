"""
The test vehicle named by a front end: a YAML file or ``scenario:<name or YAML path>``.

``replay --vehicle FILE.yaml`` and the node's ``vehicle`` parameter give the vehicle the
same way: a YAML file holding a scenario's ``vehicle:`` block (a whole scenario file, or
the block alone), or - the node only - ``scenario:<name or YAML path>``, the vehicle of a
``bridge_sim`` scenario (as the ``reference`` parameter names one). ``bridge_sim`` is
imported only here, when a vehicle is asked for.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple, Optional, Type

import yaml

SCENARIO_PREFIX = 'scenario:'


class VehicleSpec(NamedTuple):
    """A vehicle model and the gravity of its scenario (None: a bare ``vehicle:`` block)."""

    vehicle: Any
    gravity_m_s2: Optional[float]


def read_yaml_file(what: str, path: Any, error_cls: Type[Exception]) -> Any:
    """Return the parsed YAML file (None if empty); ``error_cls('WHAT: why')`` if it cannot."""
    try:
        return yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        msg = f'{what}: {exc.strerror or exc}'
        raise error_cls(msg) from None
    except yaml.YAMLError as exc:
        msg = f'{what}: YAML does not parse ({str(exc).splitlines()[0]})'
        raise error_cls(msg) from None


def load_vehicle(spec: str, *, what: str, error_cls: Type[Exception],
                 allow_scenario: bool = True) -> VehicleSpec:
    """
    Return the vehicle model of a vehicle file or of ``scenario:<name or YAML path>``.

    Parameters
    ----------
    spec : str
        A YAML file (a ``vehicle:`` block or a scenario holding one) or, with
        ``allow_scenario``, ``scenario:<name or YAML path>``.
    what : str
        How the front end names the value (``'--vehicle v.yaml'``), first in messages.
    error_cls : type
        The exception raised (a ``DrivebyError`` subclass of the front end).
    allow_scenario : bool
        Accept the ``scenario:`` form.

    Returns
    -------
    VehicleSpec
        The ``bridge_sim`` vehicle model; the scenario's gravity, m/s^2, when the file or
        name is a scenario.

    Raises
    ------
    error_cls
        One line naming ``what``: no such file, not YAML, not a mapping, an unknown
        scenario or vehicle model, or a bad vehicle parameter.

    """
    from bridge_sim.errors import BridgeSimError
    from bridge_sim.vehicles import vehicle_from_dict
    if allow_scenario and spec.startswith(SCENARIO_PREFIX):
        from bridge_sim.scenario import load_scenario
        try:
            scenario = load_scenario(spec[len(SCENARIO_PREFIX):])
        except BridgeSimError as exc:
            msg = f'{what}: {exc}'
            raise error_cls(msg) from None
        return VehicleSpec(scenario.vehicle, float(scenario.gravity_m_s2))
    data = read_yaml_file(what, spec, error_cls)
    gravity = None
    if isinstance(data, dict) and isinstance(data.get('vehicle'), dict):
        gravity = data.get('gravity_m_s2')
        data = data['vehicle']
    if not isinstance(data, dict):
        msg = f'{what}: expected a mapping (a vehicle: block or a scenario)'
        raise error_cls(msg)
    try:
        vehicle = vehicle_from_dict(data)
    except BridgeSimError as exc:
        msg = f'{what}: {exc}'
        raise error_cls(msg) from None
    try:
        return VehicleSpec(vehicle, None if gravity is None else float(gravity))
    except (TypeError, ValueError):
        msg = f'{what}: gravity_m_s2={gravity!r} is not a number'
        raise error_cls(msg) from None
