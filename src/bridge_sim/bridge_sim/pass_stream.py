"""
The samples of a simulated pass, ready to publish, and the wall-clock pacing of them.

ROS-free, so that ``bridge_sim_node`` stays a thin adapter and the pacing rules are
unit-tested without DDS. :func:`pass_stream` turns a
:class:`~bridge_sim.simulation.SimulationResult` into a :class:`PassStream` (int64 ns stamps,
one specific-force array per accelerometer of the vehicle, the front axle's chainage for the
odometry); :class:`Pacer` says which samples are due at a wall-clock instant, never more than
a batch cap and never beyond a limit (what the subscribers have acknowledged plus a window),
slowing the stream down rather than bursting when either bites, and measures the real-time
factor it achieved.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from bridge_sim.errors import BridgeSimError
from bridge_sim.simulation import SensorTrace  # noqa: F401 (re-exported for callers)


@dataclass(frozen=True)
class PassStream:
    """The samples of one pass, ready to publish (plain numpy, no messages)."""

    t_ns: np.ndarray
    """Stamps of every simulation step, int64 ns (sim time)."""
    sensor_names: Tuple[str, ...]
    """Accelerometer names (``''``: the single sensor of a one-sensor vehicle)."""
    forces_m_s2: Tuple[np.ndarray, ...]
    """Ideal vertical specific force of each accelerometer (gravity included), m/s^2."""
    chainage_m: np.ndarray
    """Chainage of the test vehicle's first axle (0 at the entry support), m."""
    speed_m_s: np.ndarray
    odom_every: int
    """Odometry is published for steps ``0, odom_every, 2 * odom_every, ...``."""
    clock_every: int
    length_m: float
    """Bridge length (for progress), m."""

    @property
    def specific_force_m_s2(self) -> np.ndarray:
        """Specific force of the first accelerometer, m/s^2."""
        return self.forces_m_s2[0]

    @property
    def end_ns(self) -> int:
        """Stamp of the last sample, ns."""
        return int(self.t_ns[-1])

    @property
    def dt_ns(self) -> int:
        """Return the simulation step, ns (median interval)."""
        return int(np.median(np.diff(self.t_ns)))


def pass_stream(result, *, t0_ns: int, odom_rate_hz: float, clock_rate_hz: float,
                length_m: float) -> PassStream:
    """
    Turn a :class:`~bridge_sim.simulation.SimulationResult` into a :class:`PassStream`.

    Parameters
    ----------
    result : SimulationResult
        ``time_s (N,)``, ``chainage_m (N, axles)``, ``speed_m_s``, the sensor traces
        (``result.sensors``).
    t0_ns : int
        Sim-time stamp given to ``result.time_s == 0``, ns.
    odom_rate_hz, clock_rate_hz : float
        Rates of the odometry and the clock, Hz (rounded to whole steps).
    length_m : float
        Bridge length, m.

    Returns
    -------
    PassStream

    Raises
    ------
    BridgeSimError
        Fewer than 2 steps, or a sensor trace of another length than ``time_s``.

    """
    time_s = np.asarray(result.time_s, dtype=np.float64)
    if time_s.ndim != 1 or time_s.size < 2:
        msg = f'simulation result has {time_s.size} steps; need at least 2'
        raise BridgeSimError(msg)
    dt_s = float(np.median(np.diff(time_s)))
    t_ns = t0_ns + np.round(time_s * 1e9).astype(np.int64)
    traces = tuple(result.sensors)
    forces = tuple(np.asarray(s.specific_force_m_s2, dtype=np.float64) for s in traces)
    for trace, force in zip(traces, forces):
        if force.shape != time_s.shape:
            msg = (f'sensor {trace.name!r}: {force.shape} specific-force samples for '
                   f'{time_s.size} steps')
            raise BridgeSimError(msg)
    chain = np.asarray(result.chainage_m, dtype=np.float64)
    chain = chain[:, 0] if chain.ndim == 2 else chain
    speed = np.broadcast_to(np.asarray(result.speed_m_s, dtype=np.float64), time_s.shape)
    return PassStream(t_ns=t_ns, sensor_names=tuple(s.name for s in traces),
                      forces_m_s2=forces, chainage_m=chain, speed_m_s=np.array(speed),
                      odom_every=steps_per_sample(odom_rate_hz, dt_s),
                      clock_every=steps_per_sample(clock_rate_hz, dt_s),
                      length_m=float(length_m))


def steps_per_sample(rate_hz: float, dt_s: float) -> int:
    """Return the whole number of steps of ``dt_s`` s closest to one period of ``rate_hz``."""
    return max(1, int(round(1.0 / (rate_hz * dt_s))))


def messages_per_sim_second(stream: PassStream) -> float:
    """Total messages (every Imu + Odometry + Clock) published per simulated second."""
    dt_s = stream.dt_ns * 1e-9
    return (len(stream.sensor_names) + 1.0 / stream.odom_every
            + 1.0 / stream.clock_every) / dt_s


class Pacer:
    """
    Decide which samples are due at each wall-clock instant.

    Sim time advances ``rtf`` times as fast as the wall clock from an anchor. At most
    ``max_batch`` samples are released per call, and none at or beyond ``limit`` (the
    caller's flow control, e.g. acknowledged samples plus a window). When either cap bites,
    the anchor moves so that the stream slows down instead of bursting later; ``behind``
    turns True (for the batch cap) and ``held`` counts the calls stopped by ``limit``.

    Parameters
    ----------
    t_ns : numpy.ndarray
        Increasing stamps of the samples, int64 ns.
    rtf : float
        Real-time factor (simulated seconds per wall second).
    max_batch : int
        Most samples released by one :meth:`due` call.

    """

    def __init__(self, t_ns: np.ndarray, rtf: float, max_batch: int):
        self.t_ns = t_ns
        self.rtf = float(rtf)
        self.max_batch = int(max_batch)
        self.next_index = 0
        self.behind = False
        self.held = 0
        self._anchor_wall = None
        self._anchor_sim_ns = None
        self._first_wall = None

    def set_rtf(self, rtf: float, now_s: float) -> None:
        """Change the factor from wall time ``now_s`` (s) on (re-anchors, no jump)."""
        if self._anchor_wall is not None:
            self._reanchor(now_s)
        self.rtf = float(rtf)

    def _reanchor(self, now_s: float) -> None:
        self._anchor_wall = now_s
        idx = min(self.next_index, self.t_ns.size - 1)
        self._anchor_sim_ns = int(self.t_ns[idx]) - (
            int(self.t_ns[idx] - self.t_ns[idx - 1]) if idx > 0 else 0)

    def due(self, now_s: float, limit: Optional[int] = None) -> slice:
        """
        Return the slice of samples to publish at wall time ``now_s`` (may be empty).

        Parameters
        ----------
        now_s : float
            Monotonic wall time, s.
        limit : int, optional
            Release no sample with an index at or beyond this one.

        Returns
        -------
        slice
            ``start`` is the first unreleased sample; everything in it is released now.

        """
        if self._anchor_wall is None:
            self._anchor_wall = self._first_wall = now_s
            self._anchor_sim_ns = int(self.t_ns[0])
        target_ns = self._anchor_sim_ns + int((now_s - self._anchor_wall) * self.rtf * 1e9)
        stop = int(np.searchsorted(self.t_ns, target_ns, side='right'))
        start = self.next_index
        cap = start + self.max_batch
        if limit is not None and limit < min(stop, cap):
            stop = max(int(limit), start)
            self.held += 1
            self.next_index = stop
            self._reanchor(now_s)
        elif stop > cap:
            stop = cap
            self.behind = True
            self.next_index = stop
            self._reanchor(now_s)
        else:
            self.next_index = max(stop, start)
        return slice(start, self.next_index)

    def next_due_s(self) -> Optional[float]:
        """Return the wall time (s) at which the next sample falls due; None if done."""
        if self.done or self._anchor_wall is None:
            return None if self.done else 0.0
        ahead_ns = int(self.t_ns[self.next_index]) - self._anchor_sim_ns
        return self._anchor_wall + ahead_ns * 1e-9 / self.rtf

    def sim_released_s(self) -> float:
        """Return the simulated time released so far, s (first sample to last released)."""
        if self.next_index == 0:
            return 0.0
        return (int(self.t_ns[self.next_index - 1]) - int(self.t_ns[0])) * 1e-9

    def achieved_rtf(self, now_s: float) -> float:
        """Return the real-time factor achieved since the first :meth:`due`; 0 before."""
        if self._first_wall is None or now_s <= self._first_wall:
            return 0.0
        return self.sim_released_s() / (now_s - self._first_wall)

    @property
    def done(self) -> bool:
        """Return True once every sample was released."""
        return self.next_index >= self.t_ns.size
