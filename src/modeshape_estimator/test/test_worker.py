"""The estimation worker: jobs run off the caller's thread; each is processed or reported."""
import threading
import time

import pytest

from modeshape_estimator.errors import IdentificationError
from modeshape_estimator.worker import EstimationWorker


class Log:
    """What the callbacks saw (thread-safe)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.done, self.failed, self.dropped, self.threads = [], [], [], set()

    def add(self, name, item):
        with self.lock:
            getattr(self, name).append(item)


def slow_worker(log, *, delay_s=0.2, max_queued=2, fail_on=()):
    def process(job):
        log.threads.add(threading.get_ident())
        time.sleep(delay_s)         # a slow estimate
        if job in fail_on:
            msg = f'no peak in job {job}'
            raise IdentificationError(msg)
        log.add('done', job)
    return EstimationWorker(process, on_failure=lambda j, t: log.add('failed', (j, t)),
                            on_dropped=lambda j, t: log.add('dropped', (j, t)),
                            max_queued=max_queued)


def test_a_slow_estimate_never_loses_a_passage_silently():
    log = Log()
    w = slow_worker(log)
    w.start()
    accepted = [w.submit(k) for k in range(6)]     # far faster than 0.2 s per job
    # one runs, two wait, the other three are reported at once (the queue holds two)
    assert sum(accepted) in (2, 3) and len(log.dropped) == 6 - sum(accepted)
    assert all('cannot keep up' in t for _, t in log.dropped)
    assert w.close(timeout_s=5.0) == 0
    ran = [k for k, ok in zip(range(6), accepted) if ok]
    assert log.done == ran                         # in order
    assert sorted(log.done + [j for j, _ in log.dropped]) == list(range(6))
    assert w.processed == len(ran) and w.reported == 6 - len(ran)
    assert threading.get_ident() not in log.threads     # never on the caller's thread


def test_closing_before_the_queue_drains_reports_the_rest():
    log = Log()
    w = slow_worker(log, delay_s=0.3, max_queued=8)
    w.start()
    for k in range(5):
        assert w.submit(k)
    left = w.close(timeout_s=0.1)          # the first job is still running
    assert left == 4 and [j for j, _ in log.dropped] == [1, 2, 3, 4]
    assert all('still queued' in t for _, t in log.dropped)
    assert not w.submit(9) and log.dropped[-1][0] == 9 and 'shutting down' in \
        log.dropped[-1][1]
    deadline = time.monotonic() + 5.0
    while w.alive:                         # the job in hand finishes, then the thread ends
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert log.done == [0] and w.processed + w.reported == 6


def test_a_failing_job_is_reported_and_the_next_one_runs():
    log = Log()
    w = slow_worker(log, delay_s=0.0, max_queued=4, fail_on=(1,))
    w.start()
    for k in range(3):
        w.submit(k)
    w.close(timeout_s=5.0)
    assert log.done == [0, 2] and w.failed == 1
    assert log.failed == [(1, 'estimation failed: no peak in job 1')]


def test_a_bug_in_a_job_is_reported_with_its_traceback():
    log = Log()

    def process(job):
        return 1 / 0
    w = EstimationWorker(process, on_failure=lambda j, t: log.add('failed', (j, t)))
    w.start()
    w.submit('job')
    w.close(timeout_s=5.0)
    ((job, text),) = log.failed
    assert job == 'job' and text.startswith('unexpected ZeroDivisionError') and \
        'Traceback' in text


def test_queue_bound_is_checked():
    with pytest.raises(ValueError, match='max_queued=0'):
        EstimationWorker(lambda j: None, on_failure=print, max_queued=0)


def test_a_caller_that_can_wait_gets_a_place_instead_of_a_report():
    log = Log()
    w = slow_worker(log, delay_s=0.1, max_queued=1)
    w.start()
    # back-pressure: each submit waits for the place the running job frees
    assert all(w.submit(k, wait_s=30.0) for k in range(4))
    assert w.close(timeout_s=10.0) == 0
    assert log.done == [0, 1, 2, 3] and not log.dropped and w.reported == 0


def test_a_wait_that_runs_out_reports_the_job_with_the_wait():
    gate = threading.Event()
    log = Log()
    w = EstimationWorker(lambda job: gate.wait(30.0), max_queued=1,
                         on_failure=lambda j, t: log.add('failed', (j, t)),
                         on_dropped=lambda j, t: log.add('dropped', (j, t)))
    w.start()
    # job 1 gets its place once the worker took job 0 (which then blocks): the queue is full
    assert w.submit(0) and w.submit(1, wait_s=5.0)
    assert not w.submit(2, wait_s=0.05)
    assert [j for j, _ in log.dropped] == [2]
    assert 'cannot keep up) after a wait of 0.05 s' in log.dropped[0][1]
    gate.set()
    assert w.close(timeout_s=10.0) == 0
