"""Per-passage output files: atomic writes, raw-message epochs, unwritable folders."""
import errno
from pathlib import Path

import pytest

from modeshape_estimator.outputs import atomic_write, PassageOutputs, RawLog

NS = 1_000_000_000


def test_a_crash_while_writing_leaves_no_file_under_the_final_name(tmp_path):
    target = tmp_path / 'shapes.png'

    def crash(tmp):
        Path(tmp).write_bytes(b'\x89PNG half')
        raise OSError(errno.EIO, 'Input/output error')
    with pytest.raises(OSError):
        atomic_write(target, crash)
    assert list(tmp_path.iterdir()) == []
    atomic_write(target, lambda tmp: Path(tmp).write_text('whole'))
    assert [p.name for p in tmp_path.iterdir()] == ['shapes.png']
    assert target.read_text() == 'whole'


def test_raw_log_keeps_a_replayed_drive_apart_from_the_first_play():
    log = RawLog()
    for k in range(10):                        # first play, stamps 0..9 s
        log.append(100 + k, b'a%d' % k, k * NS)
    for k in range(10):                        # played again: stamps back to 0 s
        log.append(200 + k, b'b%d' % k, k * NS)
    assert log.epoch == 1
    assert log.window(2 * NS, 4 * NS) == [(202, b'b2'), (203, b'b3'), (204, b'b4')]
    assert log.window(2 * NS, 4 * NS, epoch=0) == [(102, b'a2'), (103, b'a3'), (104, b'a4')]
    log.trim_before(5 * NS)                    # the old epoch goes, then the old stamps
    assert [d for _, d in log.window(0, 10 * NS)] == [b'b%d' % k for k in range(5, 10)]
    assert len(log) == 5 and log.last_stamp_ns() == 9 * NS


def test_a_small_step_back_is_not_a_new_epoch():
    log = RawLog(min_jump_s=1.0)
    for t in (0, NS, 2 * NS, int(1.5 * NS), 3 * NS):
        log.append(0, b'', t)
    assert log.epoch == 0


def test_an_unwritable_folder_is_reported_and_retried(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    seen = []
    out = PassageOutputs(str(blocker / 'out'), log_error=seen.append)
    assert out.error and 'not writable' in out.error and seen == [out.error]
    assert out.passage_dir(0) is None
    blocker.unlink()                           # the disk was cleared: next passage works
    folder = out.passage_dir(1)
    assert folder == blocker / 'out' / 'passage_001' and folder.is_dir() and out.error == ''


def test_no_folder_writes_nothing(tmp_path):
    out = PassageOutputs('', log_error=print)
    assert not out.enabled and out.passage_dir(0) is None and out.error == ''
