"""
Per-passage output files: the raw input messages, ``result.json`` and the plots.

With an output folder set, each complete passage gets ``<output_dir>/passage_<NNN>/``
holding ``input_bag/`` (the raw messages of the passage as received, to be written
*before* estimating, so nothing is lost if estimation fails), ``result.json``,
``shapes.png`` and ``spectrum.png``. Every file is written under a hidden name beside its
final one and then renamed, so a crash never leaves half a file under the final name.

Nothing here raises for a full disk or a folder that cannot be written: the failure is
kept in :attr:`PassageOutputs.error` and handed to a log callback, and the caller goes on
(results are still published). :class:`RawLog` keeps the raw messages of one topic until
a passage needs them.
"""
from collections import deque
import os
from pathlib import Path
from typing import Callable, List, Optional, Sequence, Tuple

from driveby_common import drive_bag

from .errors import EstimatorError

__all__ = ['atomic_write', 'PassageOutputs', 'raw_window', 'RawLog']

_NS = 1_000_000_000


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """
    Write a file under a hidden name beside ``path``, then rename it to ``path``.

    Parameters
    ----------
    path : Path
        Final name.
    write : callable
        ``write(tmp)`` writes the whole file at ``tmp``.

    Raises
    ------
    OSError
        Whatever ``write`` or the rename raised (the hidden file is removed).

    """
    tmp = path.with_name(f'.{path.stem}.tmp{os.getpid()}{path.suffix}')
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class RawLog:
    """
    Raw (receive stamp, CDR bytes, sample stamp) messages of one topic, trimmed by stamp.

    A sample stamp that goes back by ``min_jump_s`` or more (a new drive, a replay) starts a
    new *epoch*, the same rule as :class:`~modeshape_estimator.passage.LiveStream`, so the
    messages of a replayed drive are never mixed into the window of the first play.

    Parameters
    ----------
    min_jump_s : float
        Smallest jump back of the stamps that starts a new epoch, s.

    """

    def __init__(self, *, min_jump_s: float = 1.0):
        self.items = deque()
        self.epoch = 0
        self._min_jump_ns = int(round(min_jump_s * _NS))
        self._last = None

    def __len__(self) -> int:
        """Return the number of messages held."""
        return len(self.items)

    def append(self, recv_ns: int, data: bytes, t_ns: int) -> None:
        """Keep one message (receive stamp ns, serialised bytes, its sample stamp ns)."""
        if self._last is not None and t_ns <= self._last - self._min_jump_ns:
            self.epoch += 1
        self._last = t_ns
        self.items.append((recv_ns, data, t_ns, self.epoch))

    def window(self, t0_ns: int, t1_ns: int, *, epoch: Optional[int] = None
               ) -> List[Tuple[int, bytes]]:
        """
        Return (receive stamp, bytes) of the messages stamped in [t0_ns, t1_ns].

        Parameters
        ----------
        t0_ns, t1_ns : int
            Sample-stamp window, ns.
        epoch : int, optional
            Only messages of this epoch (default: the current one).

        Returns
        -------
        list of (int, bytes)
            In arrival order.

        """
        e = self.epoch if epoch is None else epoch
        return [(r, d) for r, d, t, k in self.items if k == e and t0_ns <= t <= t1_ns]

    def last_stamp_ns(self) -> Optional[int]:
        """Return the sample stamp of the newest message, ns (None when empty)."""
        return self.items[-1][2] if self.items else None

    def trim_before(self, t_ns: int) -> None:
        """Drop the messages of earlier epochs and those stamped before ``t_ns``."""
        while self.items and (self.items[0][3] < self.epoch or self.items[0][2] < t_ns):
            self.items.popleft()

    def clear(self) -> None:
        """Drop every message."""
        self.items.clear()


class PassageOutputs:
    """
    Writer of the per-passage folders under one output folder.

    Parameters
    ----------
    output_dir : str
        Output folder ('' = write nothing).
    log_error : callable
        Called with a one-line message for every failure (also kept in :attr:`error`).

    """

    def __init__(self, output_dir: str, *, log_error: Callable[[str], None]):
        self.output_dir = output_dir
        self.error = ''
        self._log = log_error
        self.check()

    @property
    def enabled(self) -> bool:
        """Return True when an output folder is set."""
        return bool(self.output_dir)

    def _fail(self, text: str) -> None:
        self.error = text
        self._log(text)

    def check(self) -> str:
        """
        Make the output folder and check it can be written.

        Returns
        -------
        str
            '' when it can (or no folder is set), else the reason (also in :attr:`error`).

        """
        if not self.output_dir:
            self.error = ''
            return ''
        try:
            Path(self.output_dir).mkdir(parents=True, exist_ok=True)
            probe = Path(self.output_dir) / f'.write_test_{os.getpid()}'
            probe.write_text('')
            probe.unlink()
            self.error = ''
        except OSError as exc:
            self._fail(f'output_dir {self.output_dir!r} is not writable ({exc}); results are '
                       f'only published')
        return self.error

    def passage_dir(self, index: int) -> Optional[Path]:
        """
        Return the folder of passage ``index``, made if needed (None if it cannot be).

        A folder that could not be written before is checked again first: a full disk may
        have been cleared meanwhile.
        """
        if not self.output_dir or (self.error and self.check()):
            return None
        folder = Path(self.output_dir) / f'passage_{index:03d}'
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self._fail(f'cannot create {folder}: {exc}')
            return None
        return folder

    def _write(self, what: str, fn: Callable[[], None]) -> bool:
        try:
            fn()
            return True
        except (OSError, EstimatorError, drive_bag.DriveBagError) as exc:
            self._fail(f'{what} not written: {exc}')
            return False

    def write_input(self, folder: Path, imu: Sequence, odom: Sequence, *, imu_topic: str,
                    odom_topic: str, storage: str, extra: Sequence = ()) -> bool:
        """
        Record the raw messages of a passage as ``folder/input_bag``.

        Parameters
        ----------
        folder : Path
            The passage folder.
        imu, odom : sequence of (int, bytes)
            Receive stamp (ns) and serialised message of each IMU / odometry message.
        imu_topic, odom_topic : str
            Topic names to record them under.
        storage : str
            ``mcap`` or ``sqlite3``.
        extra : sequence of (topic, msgtype, sequence of (int, bytes))
            Further streams of the passage (other accelerometers), recorded as they are.

        Returns
        -------
        bool
            True when written (else the failure is in :attr:`error`).

        """
        return self._write('input bag', lambda: drive_bag.record_passage(
            folder / 'input_bag', imu, odom, imu_topic=imu_topic, odom_topic=odom_topic,
            storage=storage, extra=extra, overwrite=True))

    def write_result(self, folder: Path, result) -> bool:
        """
        Write ``result.json``, ``shapes.png`` and ``spectrum.png`` of a result.

        Parameters
        ----------
        folder : Path
            The passage folder.
        result : EstimationResult
            What to write.

        Returns
        -------
        bool
            True when all three were written (else the last failure is in :attr:`error`).

        """
        from . import plots
        ok = self._write('result.json', lambda: atomic_write(
            folder / 'result.json', lambda tmp: tmp.write_text(result.to_json(indent=2) + '\n')))
        ok &= self._write('shapes.png', lambda: atomic_write(
            folder / 'shapes.png', lambda tmp: plots.plot_shapes(result, tmp)))
        ok &= self._write('spectrum.png', lambda: atomic_write(
            folder / 'spectrum.png', lambda tmp: plots.plot_spectrum(result, tmp)))
        return bool(ok)


def raw_window(passage) -> Tuple[int, int]:
    """
    Return the stamps (ns) spanned by a passage's cut record, to pick its raw messages.

    Parameters
    ----------
    passage : Passage
        A cut passage (``t0_ns``, ``fs_hz``, ``accel_m_s2``).

    Returns
    -------
    (int, int)
        First and last sample stamps, ns.

    """
    n = passage.accel_m_s2.size
    return passage.t0_ns, passage.t0_ns + int(round((n - 1) / passage.fs_hz * _NS))
