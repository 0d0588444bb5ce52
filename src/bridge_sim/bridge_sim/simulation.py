"""
Simulated passages: a scenario's test vehicle, traffic, road and deck loads, integrated.

:func:`simulate` turns a :class:`~bridge_sim.scenario.Scenario` into contact chainage
histories (the test vehicle's contacts at their offsets behind the front axle, the
accompanying traffic, the Poisson stream), the road under every contact (ISO 8608 or
measured profile plus expansion joints, one profile for all wheels), optional ambient
deck forces, and integrates them with :func:`bridge_sim.coupled.integrate_vehicles`. The
result holds the test vehicle's DOFs, contacts and accelerometer traces
(:class:`SensorTrace`). The integration itself lives in :mod:`bridge_sim.coupled` (its
public names are re-exported here).
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import scipy.fft
import scipy.optimize

from bridge_sim.beam import BeamModel
from bridge_sim.coupled import (combine_vehicles, CoupledResponse, CoupledState,
                                DENSE_INVERSE_MAX_DOF, integrate, integrate_vehicles,
                                static_state, static_state_system, VehicleSystem)
from bridge_sim.errors import SimulationError
from bridge_sim.joints import bump_profile
from bridge_sim.traffic import draw_stream, draw_traffic
from bridge_sim.vehicles import sprung_mass_matrices

__all__ = ['ambient_forces', 'combine_vehicles', 'CoupledResponse', 'CoupledState',
           'DENSE_INVERSE_MAX_DOF', 'integrate', 'integrate_vehicles', 'Kinematics',
           'lead_axle_motion', 'SensorTrace', 'simulate', 'SimulationError', 'SimulationResult',
           'static_state',
           'static_state_system', 'VehicleSystem']

ROUGHNESS_STREAM = 1
TRAFFIC_STREAM = 2
AMBIENT_STREAM = 3
STREAM_STREAM = 4


class SensorTrace(NamedTuple):
    """
    One accelerometer's ideal output over a run (N steps).

    Attributes
    ----------
    name : str
        Accelerometer name ('' for a single-sensor vehicle: topic ``/bridge_sim/imu``).
    mount : str
        ``'body'`` or ``'axle'``.
    chainage_m : numpy.ndarray (N,)
        Chainage of the sensor (m, 0 at the entry support).
    specific_force_m_s2 : numpy.ndarray (N,)
        Vertical specific force (m/s^2): vertical acceleration + g (+g at rest); a body
        sensor includes the pitch lever arm.

    """

    name: str
    mount: str
    chainage_m: np.ndarray
    specific_force_m_s2: np.ndarray


class SimulationResult(NamedTuple):
    """
    Output of :func:`simulate` (N steps, ``a`` test-vehicle axles, ``t`` traffic cars).

    Attributes
    ----------
    time_s : (N,)
        Time from the start of the run (s); the front axle is at ``-approach_m`` at 0.
    chainage_m : (N, a)
        Chainage of each test-vehicle axle (m, 0 at the entry support), front first.
    speed_m_s : (N,)
        Speed of the test vehicle (m/s).
    body_disp_m, body_vel_m_s, body_acc_m_s2 : (N, n)
        Motion of the test vehicle's DOFs from static equilibrium on a smooth rigid road
        (positive up): one sprung mass per axle for a train; heave, pitch (rad, + nose
        up) and each axle for a two-axle vehicle.
    contact_disp_m : (N, a)
        Road elevation plus bridge displacement under each wheel (m).
    contact_force_n : (N, a)
        Force of each wheel on the road/deck, positive downward (``m g`` at rest).
    road_m : (N, a)
        Road elevation under each wheel (m).
    bridge_disp_m : (N, n_nodes) or None
        Nodal vertical bridge displacement (``record_bridge=True``).
    nodes_x_m : (n_nodes,)
        Node chainages of the bridge mesh.
    traffic_chainage_m, traffic_contact_force_n : (N, t)
        Other vehicles: the Table-2 traffic first, then the traffic stream (empty second
        axis without traffic).
    traffic_speed_m_s : (t,)
        Their drawn speeds, negative for stream vehicles in the reverse lane.
    entry_time_s, exit_time_s : float
        Times at which the first axle reaches chainage 0 and L.
    gravity_m_s2 : float
    pass_index : int
    scenario : Scenario
    sensors : tuple of SensorTrace
        The accelerometers, the single (or first) sensor first.

    """

    time_s: np.ndarray
    chainage_m: np.ndarray
    speed_m_s: np.ndarray
    body_disp_m: np.ndarray
    body_vel_m_s: np.ndarray
    body_acc_m_s2: np.ndarray
    contact_disp_m: np.ndarray
    contact_force_n: np.ndarray
    road_m: np.ndarray
    bridge_disp_m: np.ndarray | None
    nodes_x_m: np.ndarray
    traffic_chainage_m: np.ndarray
    traffic_contact_force_n: np.ndarray
    traffic_speed_m_s: np.ndarray
    entry_time_s: float
    exit_time_s: float
    gravity_m_s2: float
    pass_index: int
    scenario: object
    sensors: tuple = ()

    @property
    def t_ns(self):
        """Time stamps as int64 nanoseconds from the start of the run."""
        return np.round(self.time_s * 1e9).astype(np.int64)

    @property
    def specific_force_m_s2(self):
        """Ideal output of the first accelerometer: vertical acceleration + gravity."""
        if self.sensors:
            return self.sensors[0].specific_force_m_s2
        return self.body_acc_m_s2[:, 0] + self.gravity_m_s2


class Kinematics(NamedTuple):
    """Prescribed motion of the test vehicle's first axle."""

    time_s: np.ndarray
    chainage_m: np.ndarray
    speed_m_s: np.ndarray
    entry_time_s: float
    exit_time_s: float


def lead_axle_motion(*, speed_m_s, start_m, distance_m, dt_s, variation=0.0, cycles=1.0,
                     bridge_length_m):
    """
    Time, chainage and speed of the first axle over ``distance_m`` from ``start_m``.

    Speed ``v(t) = v0 (1 + variation sin(2 pi cycles t / T0))`` with ``T0 = distance/v0``;
    chainage is its integral. The run ends at the first step at or after the time the
    distance is covered.
    """
    v0 = float(speed_m_s)
    t0 = distance_m / v0
    om = 2.0 * np.pi * cycles / t0

    def pos(t):
        t = np.asarray(t, float)
        if variation == 0.0:
            return start_m + v0 * t
        return start_m + v0 * t + v0 * variation / om * (1.0 - np.cos(om * t))

    def time_at(xq):
        if variation == 0.0:
            return (xq - start_m) / v0
        hi = (xq - start_m) / (v0 * (1.0 - variation)) + dt_s
        return scipy.optimize.brentq(lambda t: float(pos(t)) - xq, 0.0, hi, xtol=1e-12)

    t_end = time_at(start_m + distance_m)
    n_steps = int(math.ceil(t_end / dt_s - 1e-9)) + 1
    time = np.arange(n_steps) * dt_s
    speed = v0 * (1.0 + variation * np.sin(om * time)) if variation else np.full(n_steps, v0)
    return Kinematics(time, pos(time), speed, float(time_at(0.0)),
                      float(time_at(bridge_length_m)))


def ambient_forces(model, psd_n2_per_m_hz, band_hz, n_steps, dt_s, rng):
    """
    Random nodal forces (N, shape (n_steps, n_nodes)) of a spatially white deck load.

    Node i gets an independent sum of cosines at the FFT frequencies ``k / (n dt)``
    inside ``band_hz`` with amplitudes ``sqrt(2 psd h_i df)`` and random phases, i.e. a
    one-sided PSD ``psd * h_i`` (``h_i`` the node's tributary length); the series
    repeats after ``n_fft * dt_s`` (``n_fft >= n_steps``, a fast FFT length). See
    :class:`bridge_sim.scenario.AmbientConfig`.
    """
    x = model.nodes_x_m
    trib = np.zeros(x.size)
    h = np.diff(x)
    trib[:-1] += 0.5 * h
    trib[1:] += 0.5 * h
    n = scipy.fft.next_fast_len(int(n_steps), real=True)
    df = 1.0 / (n * dt_s)
    k = np.arange(n // 2 + 1)
    f = k * df
    sel = (f >= band_hz[0]) & (f <= band_hz[1]) & (k > 0) & (2 * k < n)
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    phases = rng.uniform(0.0, 2.0 * np.pi, (x.size, int(np.sum(sel))))
    c = np.zeros((x.size, k.size), complex)
    amp = np.sqrt(2.0 * psd_n2_per_m_hz * trib * df)[:, None]
    c[:, sel] = 0.5 * n * amp * np.exp(1j * phases)
    return np.ascontiguousarray(np.fft.irfft(c, n=n, axis=1)[:, :int(n_steps)].T)


@functools.lru_cache(maxsize=8)
def _beam_model(config):
    """Return a (shared, read-only by convention) BeamModel of a frozen BeamConfig."""
    return BeamModel(config)


def _rng(scenario, stream, pass_index):
    p = int(pass_index) if scenario.redraw_per_pass else 0
    return np.random.default_rng(np.random.SeedSequence([int(scenario.seed), stream, p]))


def _traffic_motion(scenario, kin, x_test, pass_index):
    """Chainages and speeds of all contacts (test vehicle, Table-2 traffic, stream)."""
    n_steps = kin.time_s.size
    dt = scenario.dt_s
    length = scenario.bridge.length_m
    amb, stream_cfg = scenario.ambient, scenario.traffic_stream
    spinup_s = max(amb.spinup_s if amb.enabled else 0.0,
                   stream_cfg.spinup_s if stream_cfg.enabled else 0.0)
    # Spin-up: steps [0, n_spin) precede the run; the test vehicle and the Table-2 traffic
    # are held at their start positions, the stream drives and the ambient load acts. The
    # run's step 0 is the spin-up's last held state.
    n_spin = int(math.ceil(spinup_s / dt - 1e-9)) if spinup_s > 0 else 0
    t_ext = (np.arange(n_spin + n_steps) - n_spin) * dt
    traffic = draw_traffic(scenario.traffic, _rng(scenario, TRAFFIC_STREAM, pass_index))
    x_traffic = np.stack([tv.chainage_m(kin.time_s, kin.entry_time_s) for tv in traffic],
                         axis=1) if traffic else np.zeros((n_steps, 0))
    x_fixed = np.concatenate([x_test, x_traffic], axis=1)
    v_fixed = np.concatenate([np.repeat(kin.speed_m_s[:, None], x_test.shape[1], axis=1),
                              np.array([tv.speed_m_s for tv in traffic])[None, :]
                              * np.ones((n_steps, 1))], axis=1)
    if n_spin:
        x_fixed = np.concatenate([np.repeat(x_fixed[:1], n_spin, axis=0), x_fixed])
        v_fixed = np.concatenate([np.zeros((n_spin, v_fixed.shape[1])), v_fixed])
    stream = draw_stream(stream_cfg, _rng(scenario, STREAM_STREAM, pass_index),
                         t_end_s=float(kin.time_s[-1]), length_m=length)
    x_stream = np.zeros((t_ext.size, len(stream)))
    v_stream = np.zeros_like(x_stream)
    for j, sv in enumerate(stream):
        x_stream[:, j], v_stream[:, j] = sv.motion(t_ext, length, stream_cfg.lead_m)
    x_all = np.concatenate([x_fixed, x_stream], axis=1)
    speeds = np.concatenate([v_fixed, v_stream], axis=1)
    others = [tv.vehicle for tv in traffic] + [sv.vehicle for sv in stream]
    other_speeds = np.concatenate([[tv.speed_m_s for tv in traffic],
                                   [sv.direction * sv.speed_m_s for sv in stream]])
    return n_spin, x_all, speeds, others, other_speeds


def road_under(scenario, x_m, *, pass_index: int = 0) -> tuple:
    """
    Return the road elevation and slope of a scenario at chainages ``x_m``.

    One profile serves every wheel: the ISO 8608 (seeded, faded in from the start of
    the run) or measured profile, plus the expansion-joint bumps.

    Parameters
    ----------
    scenario : Scenario
        Road, joints, bridge supports and seeds.
    x_m : numpy.ndarray
        Chainages (m).
    pass_index : int
        Passage index (a new ISO draw per index when ``redraw_per_pass``).

    Returns
    -------
    z_m, dz_dx : numpy.ndarray
        Elevation (m, + up) and slope, the shape of ``x_m``.

    """
    start = -scenario.approach_m
    rough = scenario.roughness
    profile = rough.profile(seed=_rng(scenario, ROUGHNESS_STREAM, pass_index), start_m=start,
                            min_length_m=float(np.max(x_m) - start) + 1.0,
                            ramp_m=min(rough.ramp_m, scenario.approach_m))
    road, slope = profile.evaluate(x_m)
    if scenario.joints.enabled:
        z, dz = bump_profile(scenario.joints.resolve(
            [s.x_m for s in scenario.bridge.supports]), x_m)
        road, slope = road + z, slope + dz
    return road, slope


def _sensor_traces(vehicle, kin, qdd, g):
    front = kin.chainage_m
    return tuple(SensorTrace(s.name, s.mount, front - s.offset_m, qdd @ s.row + g)
                 for s in vehicle.sensors())


def simulate(scenario, *, record_bridge=False, pass_index=0, reference=False):
    """
    Simulate one passage of the scenario's test vehicle (with its traffic and road).

    With an ambient load or a traffic stream, the run is preceded by a spin-up of
    ``max(ambient.spinup_s, traffic_stream.spinup_s)`` (of those enabled) in the same
    integration: the test vehicle and the Table-2 traffic wait at their start positions,
    the stream drives and the load acts; only the run is returned (its step 0 is the
    spin-up's last step), so the bridge starts in its stationary random state.

    Parameters
    ----------
    scenario : Scenario or str
        A :class:`bridge_sim.scenario.Scenario` or a name/path for ``load_scenario``.
    record_bridge : bool
        Also return nodal bridge displacements.
    pass_index : int
        Index of the passage; changes the roughness, traffic, stream and ambient draws
        (independent random streams per index) only when the scenario sets
        ``redraw_per_pass``.
    reference : bool
        Use the dense reference solver (slow; for tests).

    Returns
    -------
    SimulationResult

    """
    from bridge_sim.scenario import load_scenario, Scenario
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    model = _beam_model(scenario.bridge)
    vehicle = scenario.vehicle
    mats = vehicle.matrices()
    length, dt = scenario.bridge.length_m, scenario.dt_s
    kin = lead_axle_motion(speed_m_s=scenario.speed_m_s, start_m=-scenario.approach_m,
                           distance_m=scenario.approach_m + length + scenario.exit_m
                           + vehicle.length_m, dt_s=dt, variation=scenario.speed_variation,
                           cycles=scenario.speed_variation_cycles, bridge_length_m=length)
    x_test = kin.chainage_m[:, None] - np.asarray(mats.contact_offset_m)[None, :]
    n_spin, x_all, speeds, others, other_speeds = _traffic_motion(scenario, kin, x_test,
                                                                  pass_index)
    road, slope = road_under(scenario, x_all, pass_index=pass_index)
    system = combine_vehicles([mats] + [sprung_mass_matrices(w.mass_kg, w.stiffness_n_m,
                                                             w.damping_n_s_m) for w in others])
    force = None
    amb = scenario.ambient
    if amb.enabled:
        force = ambient_forces(model, amb.psd_n2_per_m_hz, amb.band_hz, x_all.shape[0], dt,
                               _rng(scenario, AMBIENT_STREAM, pass_index))
    resp = integrate_vehicles(model, system, x_all, road, slope * speeds, dt_s=dt,
                              gravity_m_s2=scenario.gravity_m_s2, bridge_force_n=force,
                              record_bridge=record_bridge, reference=reference,
                              contact_speed_m_s=speeds)
    a, nq = x_test.shape[1], mats.mass.shape[0]
    run, other = slice(n_spin, None), slice(a, None)
    return SimulationResult(
        time_s=kin.time_s, chainage_m=x_test, speed_m_s=kin.speed_m_s,
        body_disp_m=resp.q[run, :nq], body_vel_m_s=resp.qd[run, :nq],
        body_acc_m_s2=resp.qdd[run, :nq], contact_disp_m=resp.contact_disp_m[run, :a],
        contact_force_n=resp.contact_force_n[run, :a], road_m=road[run, :a],
        bridge_disp_m=resp.bridge_disp_m[run] if record_bridge else None,
        nodes_x_m=model.nodes_x_m, traffic_chainage_m=x_all[run, other],
        traffic_contact_force_n=resp.contact_force_n[run, other],
        traffic_speed_m_s=other_speeds, entry_time_s=kin.entry_time_s,
        exit_time_s=kin.exit_time_s, gravity_m_s2=scenario.gravity_m_s2,
        pass_index=int(pass_index), scenario=scenario,
        sensors=_sensor_traces(vehicle, kin, resp.qdd[run, :nq], scenario.gravity_m_s2))
