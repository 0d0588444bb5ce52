"""
Cut bridge passages out of a drive: the sensor's entry at one support to its exit at the other.

A recorded drive may hold several crossings, in either direction (chainage rising from 0 to
``L`` or falling from ``L`` to 0); the live topics give one sample at a time. Two entry
points share one implementation:

* :func:`extract_passages` ``(imu_t_ns, imu_f, odom_t_ns, odom_x_m, odom_v_m_s, *,
  bridge_length_m, config=None, source='') -> list[Passage]`` for a recorded drive;
* :class:`PassageBuffer` ``(bridge_length_m=..., config=None, source='live')`` for a node:
  ``add_imu(t_ns, f)`` and ``add_odom(t_ns, x_m, v_m_s)`` return the passages completed by
  that call; ``finish()`` flushes at the end of a drive. :class:`LiveStream` wraps it for a
  live feed whose clock may jump back (a new drive, a bag played again): that starts a new
  stream instead of an error.

The modules, by what a reader looks for:

* :mod:`.record` - the passage record and its options and kinds (:class:`Passage`,
  :class:`PassageConfig`, :class:`Status`, :class:`Problem`, :class:`Direction`,
  :class:`PassageWarning`);
* :mod:`.tracker` - crossings found on the odometry (entry, exit, reversed, stopped);
* :mod:`.cutting` - one crossing cut from the samples (margins, clock, chainage, checks);
* :mod:`.checks` - stamp order, uniform clock, sample checks, vertical from gravity;
* :mod:`.buffer` - the streaming buffer and the offline front;
* :mod:`.stream` - a live feed whose clock may jump back.
"""
from .buffer import extract_passages, PassageBuffer
from .checks import MAX_ABS_M_S2, SATURATION_RUN
from .record import (Direction, Gap, MAX_TILT_DEG, Passage, PassageConfig, PassageWarning,
                     Problem, Status, WarningKind)
from .stream import LiveStream, StreamRestart
from .tracker import VehicleState

STATUS_COMPLETE = Status.COMPLETE
STATUS_PARTIAL = Status.PARTIAL
STATUS_REJECTED = Status.REJECTED

__all__ = ['Direction', 'extract_passages', 'Gap', 'LiveStream', 'MAX_ABS_M_S2',
           'MAX_TILT_DEG', 'Passage', 'PassageBuffer', 'PassageConfig', 'PassageWarning',
           'Problem', 'SATURATION_RUN', 'Status', 'STATUS_COMPLETE', 'STATUS_PARTIAL',
           'STATUS_REJECTED', 'StreamRestart', 'VehicleState', 'WarningKind']
