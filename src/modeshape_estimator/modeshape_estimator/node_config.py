"""
The estimator node's own parameters, its reference shapes and its diagnostics values.

No rclpy here: :class:`EstimatorNodeConfig` is declared as ROS parameters by
:mod:`modeshape_estimator.node` (and documented in the README from the same fields);
:func:`build_reference` turns the ``reference`` parameter into the reference shapes and
:func:`mode_trust_values` a result's per-mode trust into ``/diagnostics`` key/values.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

from bridge_sim.errors import BridgeSimError
from driveby_common import drive_bag
from driveby_common.bag.topics import imu_stream_topic
from driveby_common.config import check_fields, param

from .errors import ConfigError
from .pipeline import EstimatorConfig
from .reference import fe_reference, simply_supported_reference
from .vehicles.vehicle_file import SCENARIO_PREFIX

__all__ = ['build_reference', 'EstimatorNodeConfig', 'mode_trust_values']


@dataclass(frozen=True)
class EstimatorNodeConfig:
    """Parameters of the node itself (the estimator's own are ``EstimatorConfig``)."""

    reference: str = param(
        'simply_supported', 'Reference shapes for MAC: none, simply_supported (sin n pi x / L) '
        'or scenario:<name or YAML path> (FE modes of a bridge_sim scenario)')
    output_dir: str = param('', 'Folder for per-passage outputs (input bag, result.json, '
                            'shapes.png, spectrum.png); empty = write nothing')
    qos_depth: int = param(2000, 'History depth of the RELIABLE, KEEP_LAST subscriptions '
                           '(backpressure false)', lo=1, hi=1_000_000, read_only=True)
    backpressure: bool = param(
        True, 'The source waits for its readers (simulator, play): KEEP_ALL subscriptions, so '
        'a lagging estimator slows the source down and loses nothing; false = a source that '
        'cannot wait (a real vehicle): KEEP_LAST qos_depth, losses reported as gaps',
        read_only=True)
    lag_warn_s: float = param(5.0, "Warn (throttled) when the newest IMU stamp is this many s "
                              "behind the node's clock", lo=0.0, hi=1.0e6)
    max_passages: int = param(0, 'Exit after this many complete passages (0 = run forever)',
                              lo=0, hi=1_000_000)
    idle_flush_s: float = param(3.0, 'Wall-clock seconds without IMU samples after which the '
                                'drive counts as ended and an open passage is closed',
                                lo=0.1, hi=3600.0)
    feed_period_s: float = param(0.05, 'Wall-clock period of handing received samples to the '
                                 'passage buffer, s', lo=0.001, hi=10.0, read_only=True)
    diagnostics_period_s: float = param(1.0, 'Period of /diagnostics, wall-clock s',
                                        lo=0.05, hi=3600.0, read_only=True)
    shape_scale_m: float = param(1.0, 'Height in m of a unit mode shape on ~/mode_shapes',
                                 lo=1e-6, hi=1e6)
    marker_frame_id: str = param('bridge', 'frame_id of ~/mode_shapes', read_only=True)
    bag_storage: str = param('mcap', 'Storage of the recorded passage bags',
                             choices=('mcap', 'sqlite3'))
    record_accelerometers: Tuple[str, ...] = param(
        ('',), 'Further accelerometers recorded in each passage input bag (with output_dir): '
        '/vehicle/NAME/imu for each NAME; [\'\'] = only the estimated IMU topic',
        read_only=True)
    vehicle: str = param(
        '', "The test vehicle: '' = the single accelerometer /vehicle/imu; or a YAML file "
        "with a scenario's vehicle: block (as replay --vehicle) or scenario:<name or YAML "
        'path>. A two_axle vehicle with named accelerometers is estimated from every '
        '/vehicle/NAME/imu with its model (the passage cut on the first body '
        'accelerometer, unless /vehicle/imu is remapped)', read_only=True)

    def __post_init__(self):
        check_fields(self, ConfigError)
        try:
            [imu_stream_topic(name) for name in self.record_accelerometers if name]
        except drive_bag.DriveBagError as exc:
            msg = f'record_accelerometers={list(self.record_accelerometers)!r}: {exc}'
            raise ConfigError(msg) from None
        kind = self.reference.split(':', 1)[0]
        if kind not in ('none', 'simply_supported', 'scenario') or (
                kind == 'scenario' and not self.reference[len('scenario:'):]):
            msg = (f'reference={self.reference!r} must be none, simply_supported or '
                   'scenario:<name or YAML path>')
            raise ConfigError(msg)
        if self.vehicle.strip() != self.vehicle or self.vehicle == SCENARIO_PREFIX:
            msg = (f'vehicle={self.vehicle!r} must be empty, a YAML file or '
                   'scenario:<name or YAML path>')
            raise ConfigError(msg)


def build_reference(spec: str, estimator_config: EstimatorConfig):
    """
    Return the ``reference`` argument of ``estimate`` for a ``reference`` parameter.

    Parameters
    ----------
    spec : str
        ``none``, ``simply_supported`` or ``scenario:<name or YAML path>``.
    estimator_config : EstimatorConfig
        Bridge length and modes.

    Returns
    -------
    ReferenceModes or None
        The reference shapes (None for ``none``).

    Raises
    ------
    ConfigError
        If the scenario cannot be loaded.

    """
    if spec == 'none':
        return None
    if spec == 'simply_supported':
        return simply_supported_reference(estimator_config.bridge_length_m,
                                          estimator_config.modes)
    try:
        return fe_reference(spec[len('scenario:'):], estimator_config.modes)
    except BridgeSimError as exc:
        msg = f'reference={spec!r}: {exc}'
        raise ConfigError(msg) from exc


#: (trust key, diagnostics name) of the figures of a model-based (two-axle) fit
FIT_KEYS = (('residual', 'fit_residual'), ('condition', 'fit_condition'),
            ('frequency_std_hz', 'frequency_std_hz'), ('least_snr_db', 'least_snr_db'),
            ('band_agreement', 'band_agreement'), ('agreement_limit', 'agreement_limit'),
            ('timing_offset_s', 'timing_offset_s'))


def mode_trust_values(result) -> dict:
    """
    Return the diagnostics key/values of the per-mode trust of a result (``mode<k>_...``).

    Every mode: ``frequency_hz``, ``trusted``, ``snr_db``, ``trust_reason``; with an
    unloaded frequency ``unloaded_frequency_hz``; a two-axle model fit adds its
    ``fit_residual``, ``fit_condition``, ``frequency_std_hz``, ``least_snr_db``,
    ``band_agreement``, ``agreement_limit`` and ``timing_offset_s`` (:data:`FIT_KEYS`,
    :func:`~.vehicles.fit_trust.fit_trust`).
    """
    values = {}
    for m in result.modes:
        trust = m.trust or {}
        values[f'mode{m.mode}_frequency_hz'] = f'{m.frequency_hz:.4f}'
        values[f'mode{m.mode}_trusted'] = '' if m.trusted is None else str(bool(m.trusted))
        snr = trust.get('snr_db')
        values[f'mode{m.mode}_snr_db'] = '' if snr is None else f'{snr:.1f}'
        values[f'mode{m.mode}_trust_reason'] = str(trust.get('reason', ''))
        if m.unloaded_frequency_hz is not None:
            values[f'mode{m.mode}_unloaded_frequency_hz'] = f'{m.unloaded_frequency_hz:.4f}'
        for key, name in FIT_KEYS:      # the figures of a model fit (two-axle estimate)
            if key in trust:
                values[f'mode{m.mode}_{name}'] = ('' if trust[key] is None
                                                  else f'{trust[key]:.4g}')
    return values
