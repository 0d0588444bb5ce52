"""
Start the ROS 2 graph's executables as separate local processes (no rclpy, no launch).

This is what ``ros2 launch driveby_bringup drive.launch.py`` does on a ROS install, for machines
that only have the ROS 2 wheels: each node's own executable from
``install/<pkg>/lib/<pkg>/`` is started with ``--ros-args --params-file <yaml>`` and
remappings, with a copy of the parent's environment, a private ``ROS_DOMAIN_ID``,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_LOG_DIR``. :class:`LocalGraph` is a
context manager: on exit (also when a test fails) it stops every process it started
(SIGINT, then SIGTERM, then SIGKILL) and removes the Fast DDS shared-memory files those
processes left in ``/dev/shm`` once no living process uses them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import signal
import socket
import subprocess
import tempfile
import threading
import time
from typing import Callable, Iterable, Mapping, Optional, Sequence

from driveby_common.errors import DrivebyError

SHM_DIR = Path('/dev/shm')
"""Where Fast DDS keeps its shared-memory segments, port files and semaphores."""

VALID_DOMAIN_IDS = tuple(range(1, 102)) + tuple(range(215, 233))
"""Domain ids whose Fast DDS ports fit below 65535 on Linux (0 is left to the user)."""


def _die_with_parent():
    """
    Return a ``preexec_fn`` that makes the child get SIGTERM when its parent dies (Linux).

    Without it a test run that is killed (timeout, SIGKILL) would leave nodes running on
    the domain. The ctypes function is looked up here, before the fork, so the child only
    makes one system call before ``exec``.
    """
    try:
        import ctypes
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig = 1

    def preexec():
        prctl(pr_set_pdeathsig, int(signal.SIGTERM))
    return preexec


class GraphError(DrivebyError):
    """A graph process could not be started, died, or did not finish in time."""


def _fast_dds_port_busy(domain_id: int) -> bool:
    """Return True if the first participant's unicast port of ``domain_id`` is taken."""
    port = 7400 + 250 * domain_id + 10
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(('', port))
        except OSError:
            return True
    return False


_domain_lock = threading.Lock()
_domains_given: set = set()


DOMAIN_SHARD_ENV = 'DRIVEBY_DOMAIN_SHARD'
"""Environment variable ``'i/n'``: this process gives out only every n-th domain id from the
i-th, so n processes started together (parallel test workers) never pick the same one."""


def domain_shard(env: Optional[Mapping[str, str]] = None) -> tuple:
    """
    Return ``(i, n)`` of :data:`DOMAIN_SHARD_ENV` (``(0, 1)`` when unset).

    Raises
    ------
    GraphError
        If the value is not ``'i/n'`` with 0 <= i < n.

    """
    text = (os.environ if env is None else env).get(DOMAIN_SHARD_ENV, '').strip()
    if not text:
        return 0, 1
    try:
        i, n = (int(part) for part in text.split('/'))
    except ValueError:
        i, n = -1, 0
    if not 0 <= i < n <= len(VALID_DOMAIN_IDS):
        msg = (f'{DOMAIN_SHARD_ENV}={text!r} must be "i/n" with 0 <= i < n <= '
               f'{len(VALID_DOMAIN_IDS)}')
        raise GraphError(msg)
    return i, n


def free_domain_id(*, seed: Optional[int] = None) -> int:
    """
    Pick a ROS domain id that no local participant uses and this process has not given out.

    Parameters
    ----------
    seed : int, optional
        Start of the search (default: derived from the process id, so parallel test runs
        start in different places).

    Returns
    -------
    int
        A domain id of :data:`VALID_DOMAIN_IDS` in this process's shard
        (:func:`domain_shard`).

    Raises
    ------
    GraphError
        If every id of the shard is in use.

    """
    i, n = domain_shard()
    ids = VALID_DOMAIN_IDS[i::n]
    start = (os.getpid() if seed is None else seed) % len(ids)
    step = 7 if math.gcd(7, len(ids)) == 1 else 1       # visits every id of the shard
    with _domain_lock:
        for k in range(len(ids)):
            domain_id = ids[(start + step * k) % len(ids)]
            if domain_id in _domains_given or _fast_dds_port_busy(domain_id):
                continue
            _domains_given.add(domain_id)
            return domain_id
    msg = (f'no free ROS domain id: every id of shard {i}/{n} of 1-101, 215-232 is in use on '
           'this machine')
    raise GraphError(msg)


def _prefixes(env: Mapping[str, str]) -> list:
    return [Path(p) for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def find_executable(package: str, executable: str, *,
                    env: Optional[Mapping[str, str]] = None) -> Path:
    """Return ``<prefix>/lib/<package>/<executable>`` on ``AMENT_PREFIX_PATH`` (as ros2 run)."""
    env = os.environ if env is None else env
    for prefix in _prefixes(env):
        path = prefix / 'lib' / package / executable
        if path.is_file() and os.access(path, os.X_OK):
            return path
    msg = (f'executable {executable!r} of package {package!r} not found under '
           f'AMENT_PREFIX_PATH={env.get("AMENT_PREFIX_PATH", "")!r}: run `make build` and '
           f'start through ros2_ws/run.sh')
    raise GraphError(msg)


def package_share(package: str, *, env: Optional[Mapping[str, str]] = None) -> Path:
    """Return ``<prefix>/share/<package>`` of an installed package."""
    env = os.environ if env is None else env
    for prefix in _prefixes(env):
        path = prefix / 'share' / package
        if (path / 'package.xml').exists():
            return path
    msg = f'package {package!r} not found under AMENT_PREFIX_PATH: run `make build`'
    raise GraphError(msg)


def config_file(package: str, name: str, *, env: Optional[Mapping[str, str]] = None) -> Path:
    """Return the installed ``share/<package>/config/<name>`` (the file the launch file uses)."""
    path = package_share(package, env=env) / 'config' / name
    if not path.is_file():
        msg = f'config file {name!r} of package {package!r} not installed at {path}'
        raise GraphError(msg)
    return path


def _param_value(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        # quote so that ROS parses '1.0' or 'true' as a string, not a number / bool
        return "'" + value.replace("'", "''") + "'" if value else "''"
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_value(v) for v in value) + ']'
    return repr(value)


def ros_args(*, node_name: Optional[str] = None,
             params_files: Sequence[os.PathLike] = (),
             params: Optional[Mapping[str, object]] = None,
             remaps: Optional[Mapping[str, str]] = None,
             log_level: Optional[str] = None) -> list:
    """Build the ``--ros-args ...`` part of a node's command line."""
    args = ['--ros-args']
    if node_name:
        args += ['-r', f'__node:={node_name}']
    for path in params_files:
        args += ['--params-file', str(path)]
    for key, value in (params or {}).items():
        args += ['-p', f'{key}:={_param_value(value)}']
    for src, dst in (remaps or {}).items():
        args += ['-r', f'{src}:={dst}']
    if log_level:
        args += ['--log-level', log_level]
    return args


def _shm_files_of(pid: int) -> tuple:
    """Return the Fast DDS ``/dev/shm`` names process ``pid`` (maps, holds open)."""
    prefix = str(SHM_DIR) + '/'
    mapped, opened = set(), set()
    try:
        with open(f'/proc/{pid}/maps', encoding='utf-8', errors='replace') as fh:
            for line in fh:
                parts = line.rstrip('\n').split(None, 5)
                if len(parts) == 6 and parts[5].startswith(prefix) and 'fastrtps' in parts[5]:
                    mapped.add(parts[5][len(prefix):])
    except OSError:
        pass
    try:
        for fd in os.listdir(f'/proc/{pid}/fd'):
            try:
                target = os.readlink(f'/proc/{pid}/fd/{fd}')
            except OSError:
                continue
            if target.startswith(prefix) and 'fastrtps' in target:
                opened.add(target[len(prefix):])
    except OSError:
        pass
    return mapped, opened


def _shm_names_of(pid: int) -> set:
    """Return every Fast DDS name (``/dev/shm`` basename) that process ``pid`` uses."""
    mapped, opened = _shm_files_of(pid)
    return mapped | opened


def _shm_in_use() -> tuple:
    """Return (mapped, held open) Fast DDS names over every living process."""
    mapped, opened = set(), set()
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            m, o = _shm_files_of(int(entry))
            mapped |= m
            opened |= o
    return mapped, opened


def _fast_dds_family(name: str) -> str:
    """Reduce a Fast DDS shm file name to its segment name (``fastrtps_<id>``)."""
    if name.startswith('sem.'):
        name = name[4:]
    for suffix in ('_mutex', '_el', '_sl'):
        if name.endswith(suffix):
            name = name[:-len(suffix)]
    return name


def _list_fast_dds_shm() -> set:
    try:
        return {n for n in os.listdir(SHM_DIR) if 'fastrtps' in n}
    except OSError:
        return set()


def remove_stale_shm(candidates: Iterable[str]) -> list:
    """
    Remove the Fast DDS files of ``candidates`` whose owners are gone; return their names.

    A segment ``fastrtps_X`` comes with ``fastrtps_X_el``, which every process that owns or
    shares the segment (its creator; all users of a port segment) keeps open; processes
    that only write into a remote participant's segment map it but do not hold its
    ``_el``. A family (segment, ``_el``, ``sem.fastrtps_X_mutex``) is removed as a whole,
    only when no living process holds its ``_el`` open (or, without an ``_el`` file, when
    no living process maps or opens any of its files).
    """
    families = {_fast_dds_family(n) for n in candidates}
    if not families:
        return []
    mapped, opened = _shm_in_use()
    present = _list_fast_dds_shm()
    alive = set()
    for family in families:
        lock = family + '_el'
        if lock in present:
            if lock in opened:
                alive.add(family)
        elif any(_fast_dds_family(n) == family for n in mapped | opened):
            alive.add(family)
    removed = []
    for name in sorted(present):
        family = _fast_dds_family(name)
        if family in families and family not in alive:
            try:
                (SHM_DIR / name).unlink()
                removed.append(name)
            except OSError:
                pass
    return removed


@dataclass
class GraphProcess:
    """One started executable: its name, command line, process and captured output."""

    name: str
    argv: list
    popen: subprocess.Popen
    log_path: Path
    lines: list = field(default_factory=list)
    _reader: Optional[threading.Thread] = None

    @property
    def pid(self) -> int:
        """Process id."""
        return self.popen.pid

    @property
    def returncode(self) -> Optional[int]:
        """Exit code, or None while running (negative: killed by that signal)."""
        return self.popen.poll()

    def output(self, last: Optional[int] = None) -> str:
        """Return the captured stdout+stderr (the last ``last`` lines)."""
        lines = list(self.lines)
        return ''.join(lines[-last:] if last else lines)


class LocalGraph:
    """
    Run graph executables as separate processes on a private DDS domain.

    Parameters
    ----------
    domain_id : int, optional
        ROS domain id for every process (default: :func:`free_domain_id`).
    log_dir : path, optional
        ``ROS_LOG_DIR`` and the folder for each process's ``<name>.log`` (default: a
        temporary folder).
    env : mapping, optional
        Base environment (default: a copy of ``os.environ``; never a scrubbed one, the ROS
        wheels need their start-up variables).
    on_line : callable, optional
        ``on_line(name, line)`` called from reader threads for every output line.

    """

    def __init__(self, *, domain_id: Optional[int] = None,
                 log_dir: Optional[os.PathLike] = None,
                 env: Optional[Mapping[str, str]] = None,
                 on_line: Optional[Callable[[str, str], None]] = None):
        self.domain_id = free_domain_id() if domain_id is None else int(domain_id)
        if log_dir is None:
            log_dir = tempfile.mkdtemp(prefix='bridge_sim_graph_')
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        base = dict(os.environ if env is None else env)
        base['ROS_DOMAIN_ID'] = str(self.domain_id)
        base['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        base['ROS_LOG_DIR'] = str(self.log_dir / 'ros')
        base['PYTHONUNBUFFERED'] = '1'
        base.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
        base.setdefault('MPLBACKEND', 'Agg')
        self.env = base
        self.on_line = on_line
        self.processes: dict = {}
        self._shm_seen: set = set()
        self._shm_before = _list_fast_dds_shm()
        self.removed_shm: list = []

    # -- starting -------------------------------------------------------------------------
    def start(self, package: str, executable: str, *, name: Optional[str] = None,
              params_files: Sequence[os.PathLike] = (),
              params: Optional[Mapping[str, object]] = None,
              remaps: Optional[Mapping[str, str]] = None,
              args: Sequence[str] = (), log_level: Optional[str] = None) -> GraphProcess:
        """
        Start ``package``'s ``executable`` with ROS arguments; return its handle.

        ``name`` is both the handle's key and, when given, the node name (``__node:=``).
        The process gets SIGTERM if the thread that started it exits (Linux
        ``PR_SET_PDEATHSIG``): start graphs from the main thread.
        """
        key = name or executable
        if key in self.processes:
            msg = f'a process named {key!r} is already part of this graph'
            raise GraphError(msg)
        exe = find_executable(package, executable, env=self.env)
        argv = [str(exe), *args, *ros_args(node_name=name, params_files=params_files,
                                           params=params, remaps=remaps,
                                           log_level=log_level)]
        log_path = self.log_dir / f'{key}.log'
        popen = subprocess.Popen(
            argv, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, start_new_session=True, text=True, bufsize=1,
            preexec_fn=_die_with_parent())
        proc = GraphProcess(key, argv, popen, log_path)
        proc._reader = threading.Thread(target=self._pump, args=(proc,), daemon=True,
                                        name=f'graph-output-{key}')
        proc._reader.start()
        self.processes[key] = proc
        return proc

    def _pump(self, proc: GraphProcess) -> None:
        with open(proc.log_path, 'w', encoding='utf-8') as log:
            for line in proc.popen.stdout:
                proc.lines.append(line)
                log.write(line)
                log.flush()
                if self.on_line is not None:
                    self.on_line(proc.name, line.rstrip('\n'))

    # -- watching -------------------------------------------------------------------------
    def sample_shm(self) -> None:
        """Remember the Fast DDS files the running processes use (for the final clean-up)."""
        for proc in self.processes.values():
            if proc.popen.poll() is None:
                self._shm_seen |= _shm_names_of(proc.pid)

    def check_alive(self, *names: str) -> None:
        """Raise :class:`GraphError` with the output tail if a named (or any) process exited."""
        for key in names or tuple(self.processes):
            proc = self.processes[key]
            code = proc.popen.poll()
            if code is not None:
                msg = (f'{key} exited early with code {code}; last output:\n'
                       f'{proc.output(last=30)}')
                raise GraphError(msg)

    def wait_for_line(self, name: str, text: str, *, timeout_s: float) -> str:
        """Wait until process ``name`` printed a line containing ``text``; return that line."""
        proc = self.processes[name]
        deadline = time.monotonic() + timeout_s
        seen = 0
        while True:
            lines = list(proc.lines)
            for line in lines[seen:]:
                if text in line:
                    return line
            seen = len(lines)
            if proc.popen.poll() is not None:
                proc._reader.join(timeout=2.0)
                if len(proc.lines) > seen:
                    continue
                msg = (f'{name} exited (code {proc.popen.returncode}) before printing '
                       f'{text!r}; last output:\n{proc.output(last=30)}')
                raise GraphError(msg)
            if time.monotonic() > deadline:
                msg = (f'{name} did not print {text!r} within {timeout_s:g} s; last output:\n'
                       f'{proc.output(last=30)}')
                raise GraphError(msg)
            time.sleep(0.05)

    def wait(self, name: str, *, timeout_s: float) -> int:
        """Wait for process ``name`` to exit by itself; return its exit code."""
        proc = self.processes[name]
        deadline = time.monotonic() + timeout_s
        while proc.popen.poll() is None:
            if time.monotonic() > deadline:
                msg = (f'{name} still running after {timeout_s:g} s; last output:\n'
                       f'{proc.output(last=30)}')
                raise GraphError(msg)
            self.sample_shm()
            time.sleep(0.1)
        if proc._reader is not None:
            proc._reader.join(timeout=5.0)
        return proc.popen.returncode

    # -- stopping -------------------------------------------------------------------------
    def stop(self, *, sigint_timeout_s: float = 10.0, sigterm_timeout_s: float = 5.0) -> dict:
        """
        Stop every process (SIGINT, SIGTERM, SIGKILL) and clean shared memory.

        Returns ``{name: exit code}``; a process that exited by itself keeps its own code.
        """
        self.sample_shm()
        running = [p for p in self.processes.values() if p.popen.poll() is None]
        for sig, timeout_s in ((signal.SIGINT, sigint_timeout_s),
                               (signal.SIGTERM, sigterm_timeout_s),
                               (signal.SIGKILL, 5.0)):
            for proc in running:
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + timeout_s
            while running and time.monotonic() < deadline:
                running = [p for p in running if p.popen.poll() is None]
                time.sleep(0.05)
            running = [p for p in running if p.popen.poll() is None]
            if not running:
                break
        for proc in self.processes.values():
            if proc._reader is not None:
                proc._reader.join(timeout=2.0)
        created = _list_fast_dds_shm() - self._shm_before
        self.removed_shm += remove_stale_shm(self._shm_seen | created)
        return {name: p.popen.returncode for name, p in self.processes.items()}

    def __enter__(self) -> 'LocalGraph':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
