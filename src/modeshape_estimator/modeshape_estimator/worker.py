"""
Run estimations off the executor thread, one passage at a time, never dropping one silently.

A node receives samples on its executor while a passage is estimated (which takes from a
fraction of a second to several seconds). :class:`EstimationWorker` holds a bounded queue of
jobs and one thread that runs them in order. Every job submitted ends in exactly one of two
ways, and the count of each is kept:

* *processed*: the ``process`` callback ran (an error it raised is handed to
  ``on_failure`` with the job, the thread goes on);
* *reported*: the job could not be run - the queue was full (the estimator cannot keep up
  with the passages) or the worker was closed before it got to it - and ``on_dropped`` is
  called with the job and the reason, so the caller can put it on diagnostics and the log.

A caller whose input can wait (back-pressure: the source slows down when the node takes
its input later) submits with ``wait_s``: a full queue then makes the caller wait for a
free place, up to ``wait_s``, before the job is reported.
"""
import queue
import threading
import time
import traceback
from typing import Any, Callable, Optional

from .errors import EstimatorError

__all__ = ['EstimationWorker', 'MAX_QUEUED']

#: Jobs waiting behind the one being run before a further one is reported as not estimated.
MAX_QUEUED = 16

_STOP = object()


class EstimationWorker:
    """
    A thread that runs queued jobs in order; each job is processed or reported.

    Parameters
    ----------
    process : callable
        ``process(job)`` runs one job (on the worker thread).
    on_failure : callable
        ``on_failure(job, text)`` with a one-line reason, for a job whose ``process``
        raised.
    on_dropped : callable, optional
        ``on_dropped(job, text)`` for a job that was never run (queue full, worker closed);
        ``on_failure`` if not given.
    on_done : callable, optional
        ``on_done(job)`` after every job that was taken off the queue (processed or failed).
    warm_up : callable, optional
        Run once on the thread before the first job (e.g. compiling a kernel); an error it
        raises goes to ``on_failure(None, text)``.
    max_queued : int
        Jobs that may wait behind the running one (>= 1).
    name : str
        Thread name.

    """

    def __init__(self, process: Callable[[Any], None], *,
                 on_failure: Callable[[Any, str], None],
                 on_dropped: Optional[Callable[[Any, str], None]] = None,
                 on_done: Optional[Callable[[Any], None]] = None,
                 warm_up: Optional[Callable[[], None]] = None, max_queued: int = MAX_QUEUED,
                 name: str = 'estimator-worker'):
        if max_queued < 1:
            msg = f'max_queued={max_queued} must be >= 1'
            raise ValueError(msg)
        self._process = process
        self._on_failure = on_failure
        self._on_dropped = on_dropped if on_dropped is not None else on_failure
        self._on_done = on_done
        self._warm_up = warm_up
        self._queue = queue.Queue(maxsize=max_queued + 1)    # + the stop marker
        self._max_queued = max_queued
        self._lock = threading.Condition()     # notified when a place frees or on close
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.processed = 0      # jobs run (including those whose process raised)
        self.failed = 0         # of those, how many raised
        self.reported = 0       # jobs never run (queue full, closed)
        self.busy = False       # a job is being run

    @property
    def alive(self) -> bool:
        """Return True while the thread runs."""
        return self._thread.is_alive()

    @property
    def queued(self) -> int:
        """Return the number of jobs waiting."""
        return self._queue.qsize()

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def submit(self, job: Any, *, wait_s: float = 0.0) -> bool:
        """
        Queue a job.

        Parameters
        ----------
        job : any
            Handed to ``process``.
        wait_s : float
            Longest wait for a free place when the queue is full, s (0: report at once).

        Returns
        -------
        bool
            True when queued; False when it was reported instead (queue full or closed).

        """
        deadline = time.monotonic() + max(wait_s, 0.0)
        with self._lock:
            while not self._closed and self._queue.qsize() >= self._max_queued:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    break
                self._lock.wait(left)
            if self._closed:
                reason = 'not estimated: the estimator is shutting down'
            elif self._queue.qsize() >= self._max_queued:
                waited = f' after a wait of {wait_s:g} s' if wait_s > 0.0 else ''
                reason = (f'not estimated: {self._max_queued} passage(s) already wait for the '
                          f'estimator (it cannot keep up){waited}')
            else:
                self._queue.put_nowait(job)
                return True
        self._report(job, reason)
        return False

    def _report(self, job, reason):
        self.reported += 1
        self._on_dropped(job, reason)

    def _run(self) -> None:
        if self._warm_up is not None:
            try:
                self._warm_up()
            except Exception as exc:  # noqa: B902 - the job still runs, slower; say why
                self._on_failure(None, f'warm-up failed ({type(exc).__name__}: {exc})')
        while True:
            job = self._queue.get()
            with self._lock:
                self._lock.notify_all()         # a place is free
            if job is _STOP:
                return
            self.busy = True
            try:
                self._process(job)
            except EstimatorError as exc:
                self.failed += 1
                self._on_failure(job, f'estimation failed: {exc}')
            except Exception as exc:  # noqa: B902 - a bug: report it loudly, keep running
                self.failed += 1
                self._on_failure(job, f'unexpected {type(exc).__name__}: {exc}\n'
                                      f'{traceback.format_exc()}')
            finally:
                self.processed += 1
                self.busy = False
                if self._on_done is not None:
                    self._on_done(job)

    def close(self, timeout_s: float = 5.0) -> int:
        """
        Stop taking jobs, let the queued ones run for up to ``timeout_s``, report the rest.

        Parameters
        ----------
        timeout_s : float
            Longest wait for the queue to drain, s.

        Returns
        -------
        int
            Jobs reported as not estimated because time ran out.

        """
        with self._lock:
            if self._closed:
                return 0
            self._closed = True
            self._queue.put(_STOP)      # room kept for it: never blocks
            self._lock.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=timeout_s)
        left = 0
        while True:
            try:
                job = self._queue.get_nowait()
            except queue.Empty:
                break
            if job is not _STOP:
                left += 1
                self._report(job, f'not estimated: the estimator stopped after {timeout_s:g} s '
                                  f'with the passage still queued')
        if self._thread.is_alive():
            self._queue.put(_STOP)      # the job in hand finishes, then the thread ends
        return left
