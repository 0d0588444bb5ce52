"""
Task engine of the studies and of batch replay: one function mapped over many small cases.

A study that loops ``for case in cases: rows.append(run(case))`` becomes
``rows = map_cases(run, cases, ...)`` with the same rows in the same order. Without a
cluster the cases run here, one after the other (the loop itself). With ``workers=N`` a
``dask.distributed.LocalCluster`` of N single-threaded worker processes is started (and
closed again); with ``scheduler=ADDRESS`` an existing Dask cluster is used; with
``client=`` the caller's own ``distributed.Client``. Workers need only the project's
virtual environment (they inherit this process's environment): no ROS graph, no DDS.

Cases and results travel between processes, so both should be small (parameters or a
bag path in, a result document out). Each worker runs one task at a time and results are
collected as they finish, so a worker holds one case's data at a time. A worker process
that dies is replaced by its nanny and its tasks are rerun by the scheduler (Dask's
``allowed-failures``). Failures of the function itself either propagate (``errors='raise'``,
like the loop) or come back in place of the result as :class:`CaseError`
(``errors='capture'``), so that one bad case does not stop the rest.
"""
from contextlib import contextmanager
import sys
import time
import traceback
from typing import Any, Callable, Iterable, List, NamedTuple, Optional, TextIO, Union

from driveby_common.errors import DrivebyError

ERROR_MODES = ('raise', 'capture')


class EngineError(DrivebyError):
    """The task engine cannot be set up as asked (bad option, unreachable scheduler)."""


class CaseError(NamedTuple):
    """A case whose function raised (returned in its place with ``errors='capture'``)."""

    index: int
    kind: str
    message: str

    def describe(self) -> str:
        """Return ``'Kind: message'``, the one-line reason of the failure."""
        return f'{self.kind}: {self.message}' if self.message else self.kind


class Progress:
    """
    A text progress bar (``done/total``, rate, elapsed time) on a terminal stream.

    Parameters
    ----------
    total : int
        Number of items.
    label : str
        What is counted (``'passages'``, ``'drives'``).
    stream : file-like or None
        Where to draw; None draws nothing.

    """

    def __init__(self, total: int, *, label: str = 'cases',
                 stream: Optional[TextIO] = None) -> None:
        self.total = int(total)
        self.label = label
        self.stream = stream
        self.done = 0
        self.failed = 0
        self._t0 = time.perf_counter()

    def update(self, *, failed: bool = False) -> None:
        """Count one more item (``failed``: one that ended in an error) and redraw."""
        self.done += 1
        self.failed += int(failed)
        if self.stream is None:
            return
        width = 30
        filled = width * self.done // max(self.total, 1)
        elapsed = time.perf_counter() - self._t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        failed_text = f', {self.failed} failed' if self.failed else ''
        end = '\n' if self.done >= self.total else ''
        self.stream.write(f'\r{self.label} [{"#" * filled}{"." * (width - filled)}] '
                          f'{self.done}/{self.total} ({rate:.2f}/s, {elapsed:.1f} s'
                          f'{failed_text}){end}')
        self.stream.flush()


def progress_stream(progress: Union[bool, TextIO]) -> Optional[TextIO]:
    """
    Return the stream a progress bar draws on.

    Parameters
    ----------
    progress : bool or file-like
        True: standard error when it is a terminal (nothing in logs or pipes); False:
        none; a stream: that stream.

    Returns
    -------
    file-like or None

    """
    if progress is True:
        return sys.stderr if sys.stderr.isatty() else None
    if progress is False or progress is None:
        return None
    return progress


def _check_count(name, value, low):
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        msg = f'{name}={value!r} must be an integer >= {low}'
        raise EngineError(msg)


@contextmanager
def dask_client(*, client: Any = None, workers: Optional[int] = None,
                scheduler: Optional[str] = None):
    """
    Yield a ``distributed.Client`` (or None for the serial loop) and close what was opened.

    Parameters
    ----------
    client : distributed.Client, optional
        Used as it is and left open.
    workers : int, optional
        Start a ``LocalCluster`` of this many single-threaded worker processes (>= 1).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).

    Yields
    ------
    distributed.Client or None

    Raises
    ------
    EngineError
        More than one of the three given, ``workers`` < 1, or the scheduler unreachable.

    """
    given = [name for name, v in (('client', client), ('workers', workers),
                                  ('scheduler', scheduler)) if v is not None]
    if len(given) > 1:
        msg = f'give one of client, workers, scheduler (got {", ".join(given)})'
        raise EngineError(msg)
    if client is not None or not given:
        yield client
        return
    if workers is not None:
        _check_count('workers', workers, 1)
    from distributed import Client, LocalCluster
    cluster = own = None
    try:
        if workers is not None:
            import dask
            # no dashboard, so no use for the workers' statistical profiler (10 ms samples);
            # and glibc's own trim threshold, not Dask's 64 KiB: with it every large numpy
            # temporary goes back to the OS and is faulted in again (measured: the same
            # estimation tasks take 1.5-2.5x the time on the workers)
            environ = {k: v for k, v in
                       dask.config.get('distributed.nanny.pre-spawn-environ', {}).items()
                       if k != 'MALLOC_TRIM_THRESHOLD_'}
            with dask.config.set({'distributed.worker.profile.enabled': False,
                                  'distributed.nanny.pre-spawn-environ': environ}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                       processes=True, dashboard_address=None)
            own = Client(cluster)
        else:
            try:
                own = Client(scheduler, timeout='10s')
            except (OSError, TimeoutError, ValueError) as exc:
                msg = f'scheduler {scheduler!r} cannot be reached ({exc})'
                raise EngineError(msg) from None
        yield own
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()


def _call(fn: Callable, case: Any, index: int, capture: bool) -> Any:
    if not capture:
        return fn(case)
    try:
        return fn(case)
    except Exception as exc:  # noqa: B902 - a failed case must not stop the others
        return CaseError(index, type(exc).__name__, str(exc))


def _failed(value: Any) -> bool:
    return isinstance(value, CaseError)


def _serial(fn, cases, capture, bar):
    out = []
    for i, case in enumerate(cases):
        out.append(_call(fn, case, i, capture))
        bar.update(failed=_failed(out[-1]))
    return out


def _call_batch(fn: Callable, cases: list, start: int, capture: bool) -> list:
    return [_call(fn, case, start + k, capture) for k, case in enumerate(cases)]


TASKS_PER_WORKER = 16
MAX_AUTO_BATCH = 50


def auto_batch(n_cases: int, n_workers: int) -> int:
    """
    Cases per task when none is given: about ``TASKS_PER_WORKER`` tasks per worker thread.

    A task costs the scheduler and the worker a few milliseconds whatever it does; short
    cases (a passage estimated in tens of milliseconds) are batched so that this stays a
    small part of the run, while enough tasks remain that the workers finish together
    (the last task of a worker is at most 1/16 of its share) and the progress bar moves.

    Parameters
    ----------
    n_cases : int
        Number of cases.
    n_workers : int
        Worker threads of the cluster.

    Returns
    -------
    int
        Between 1 and ``MAX_AUTO_BATCH``.

    """
    per_task = n_cases // max(1, TASKS_PER_WORKER * n_workers)
    return max(1, min(MAX_AUTO_BATCH, per_task))


def _distributed(client, fn, cases, capture, bar, retries, batch):
    from distributed import as_completed
    if batch is None:
        batch = auto_batch(len(cases), sum(client.nthreads().values()))
    starts = list(range(0, len(cases), batch))
    futures = client.map(_call_batch, [fn] * len(starts), [cases[i:i + batch] for i in starts],
                         starts, [capture] * len(starts), pure=False, retries=retries)
    first = {f.key: i for i, f in zip(starts, futures)}
    out: List[Any] = [None] * len(cases)
    try:
        for future in as_completed(futures):
            i = first[future.key]
            n = min(batch, len(cases) - i)
            try:
                out[i:i + n] = future.result()
            except Exception as exc:  # noqa: B902 - worker lost for good (KilledWorker)
                if not capture:
                    raise
                detail = ''.join(traceback.format_exception_only(type(exc), exc)).strip()
                out[i:i + n] = [CaseError(i + k, type(exc).__name__, detail.split(': ', 1)[-1])
                                for k in range(n)]
            future.release()
            for value in out[i:i + n]:
                bar.update(failed=_failed(value))
    finally:
        client.cancel([f for f in futures if not f.done()])
    return out


def map_cases(fn: Callable[[Any], Any], cases: Iterable[Any], *, client: Any = None,
              workers: Optional[int] = None, scheduler: Optional[str] = None,
              progress: Union[bool, TextIO] = True, errors: str = 'raise',
              label: str = 'cases', retries: int = 0, batch: Optional[int] = None) -> list:
    """
    Return ``[fn(case) for case in cases]``, computed serially or as Dask tasks.

    Parameters
    ----------
    fn : callable
        Function of one case; importable by the workers (a module-level function).
    cases : iterable
        The cases (small and picklable: parameters, paths).
    client : distributed.Client, optional
        An open client to run on (left open).
    workers : int, optional
        Run on a local cluster of this many worker processes, started and closed here.
    scheduler : str, optional
        Run on the Dask cluster at this address.
    progress : bool or file-like
        Draw a progress bar (True: on standard error if it is a terminal).
    errors : {'raise', 'capture'}
        'raise': the first failure propagates, as in the loop; 'capture': a failing case
        gives a :class:`CaseError` in its place and the others go on.
    label : str
        What the progress bar counts.
    retries : int
        Extra attempts of a task that raised (Dask only; a lost worker's tasks are rerun
        regardless).
    batch : int or None
        Cases per Dask task (>= 1): more than one spreads the scheduler's cost per task
        over several short cases; a worker still runs them one after the other. None:
        :func:`auto_batch` of the number of cases and the cluster's worker threads.

    Returns
    -------
    list
        One result per case, in the order of ``cases``.

    Raises
    ------
    EngineError
        Bad options or an unreachable scheduler.
    Exception
        With ``errors='raise'``, what ``fn`` raised.

    """
    if errors not in ERROR_MODES:
        msg = f'errors={errors!r} must be one of {ERROR_MODES}'
        raise EngineError(msg)
    _check_count('retries', retries, 0)
    if batch is not None:
        _check_count('batch', batch, 1)
    cases = list(cases)
    capture = errors == 'capture'
    bar = Progress(len(cases), label=label, stream=progress_stream(progress))
    with dask_client(client=client, workers=workers, scheduler=scheduler) as dc:
        if dc is None or not cases:
            return _serial(fn, cases, capture, bar)
        return _distributed(dc, fn, cases, capture, bar, retries, batch)
