"""
A bag under its final name is always complete, whenever the writing process dies.

A child process records passages the way the estimator node does (``record_passage`` to
``passage_NNN/input_bag``, overwriting), each version with values that identify it; once
every passage was written, it is killed (SIGKILL) at several moments of the overwrites.
Every bag left under a final name must read, and hold exactly one complete version.
In-process, a failure just before the final rename or swap leaves the previous bag untouched.
"""
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from driveby_common import bag
from driveby_common.bag import writer as bag_writer

N_IMU, N_ODOM = 4000, 200

CHILD = f'''
import sys
from pathlib import Path
import numpy as np
from driveby_common import bag
out = Path(sys.argv[1])
t = 10**9 + np.arange({N_IMU}, dtype=np.int64) * 1_000_000
ot = t[::{N_IMU // N_ODOM}]
print('ready', flush=True)
for version in range(1000):
    imu = bag.encode_imu(t, np.full(t.size, float(version)))
    odom = bag.encode_odometry(ot, np.full(ot.size, float(version)), np.ones(ot.size))
    bag.record_passage(out / f'passage_{{version % 3:03d}}' / 'input_bag',
                       zip(t.tolist(), imu), zip(ot.tolist(), odom), overwrite=True)
    print('done', version, flush=True)
'''


def _check_complete(root):
    """Every bag under a final name holds one whole version; return how many were found."""
    found = 0
    for passage in sorted(root.glob('passage_*')):
        final = passage / 'input_bag'
        if not final.exists():
            continue
        rec = bag.read_drive(final)
        assert rec.recovered is None and not rec.warnings
        assert rec.imu_t_ns.size == N_IMU and rec.odom_t_ns.size == N_ODOM
        version = rec.imu_f[0, 2]
        assert np.all(rec.imu_f[:, 2] == version) and np.all(rec.odom_x_m == version)
        assert int(version) % 3 == int(passage.name[-3:])
        found += 1
    return found


def test_killed_recorder_leaves_only_complete_bags(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    for delay_s in (0.0, 0.01, 0.03, 0.06, 0.1, 0.15):   # kills while overwriting
        proc = subprocess.Popen([sys.executable, '-c', CHILD, str(tmp_path)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == 'ready', proc.stderr.read()
            while proc.stdout.readline().strip() != 'done 2':   # every passage once
                assert proc.poll() is None, proc.stderr.read()
            time.sleep(delay_s)
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
        found = _check_complete(tmp_path)
    assert found == 3, 'every passage was written at least once'
    for passage in tmp_path.glob('passage_*'):     # the next writer sweeps the dead's temp
        final = passage / 'input_bag'
        bag.record_passage(final, [(0, bag.encode_imu([0], [1.0])[0])], [], overwrite=True)
        assert [p.name for p in passage.iterdir()] == ['input_bag']


def _write(path, value, *, overwrite):
    t = 10**9 + np.arange(100, dtype=np.int64) * 10**7
    with bag.DriveBagWriter(path, overwrite=overwrite) as w:
        w.write_imu(t, np.full(t.size, value))
        w.write_odometry(t, np.zeros(t.size), np.ones(t.size))


def test_failure_before_the_swap_keeps_the_previous_bag(tmp_path, monkeypatch):
    path = tmp_path / 'drive'
    _write(path, 1.0, overwrite=False)

    def dies(_):
        raise KeyboardInterrupt('killed while flushing')

    monkeypatch.setattr(bag_writer, '_sync_tree', dies)
    with pytest.raises(KeyboardInterrupt):
        _write(path, 2.0, overwrite=True)
    assert np.all(bag.read_drive(path).imu_f[:, 2] == 1.0)
    assert [p.name for p in tmp_path.iterdir()] == ['drive']


def test_overwrite_swaps_in_one_step(tmp_path, monkeypatch):
    path = tmp_path / 'drive'
    _write(path, 1.0, overwrite=False)
    moved = []
    real = os.replace

    def spy(src, dst):
        moved.append((Path(src).name, Path(dst).name))
        return real(src, dst)

    monkeypatch.setattr(bag_writer.os, 'replace', spy)
    _write(path, 2.0, overwrite=True)
    assert np.all(bag.read_drive(path).imu_f[:, 2] == 2.0)
    if bag_writer._exchange(tmp_path / 'drive', tmp_path / 'drive'):
        assert not [m for m in moved if 'drive' in m], 'the final name never lacks a bag'
