"""
Fuzzing: any input gives a result or a typed error of ours, never another exception.

* Hypothesis (derandomised, bounded examples) drives the passage cutter and the estimator
  with arbitrary arrays and stamps - NaN/Inf, huge values, repeated, backwards or jumping
  stamps, odometry that ramps across the bridge or is arbitrary - offline
  (``extract_passages``) and streaming (``PassageBuffer`` fed in random chunks).
* 200 byte-flipped copies of small MCAP and sqlite3 bags go through ``replay``'s entry point
  in-process: the exit code is 0, 1 or 2 and stderr is at most one line, never a traceback.
"""
import io
import warnings

from hypothesis import given, HealthCheck, settings, strategies as st
from modeshape_estimator import replay_cli
from modeshape_estimator.errors import EstimatorError
from modeshape_estimator.passage import extract_passages, PassageBuffer, PassageConfig
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.result import EstimationResult
import numpy as np
import pytest
from driveby_common import drive_bag as db

NS = 1_000_000_000
FUZZ = settings(max_examples=300, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

floats_any = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def drives(draw):
    """Return (imu_t, imu_f, odom_t, odom_x, odom_v, length_m) in any state of disrepair."""
    length = draw(st.sampled_from([0.5, 5.0, 30.0]) | st.floats(0.01, 1000.0))
    fs = draw(st.sampled_from([20.0, 200.0, 200.0, 1000.0]))
    n = draw(st.integers(0, 40) | st.integers(1000, 4000))
    t0 = draw(st.sampled_from([0, 1_700_000_000 * NS, -5 * NS, 2 ** 62]))
    dt = int(NS / fs)
    kinds = draw(st.lists(st.sampled_from(['ok'] * 6 + ['dup', 'dup', 'back', 'gap', 'jit']),
                          min_size=1, max_size=4))
    steps = np.full(n, dt, dtype=np.int64)
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    for kind in kinds:
        if n == 0:
            break
        i = int(rng.integers(0, n))
        if kind == 'dup':
            steps[i] = 0
        elif kind == 'back':
            steps[i] = -dt * int(rng.integers(1, 5))
        elif kind == 'gap':
            steps[i] = dt * int(rng.integers(2, 5000))
        elif kind == 'jit':
            steps[i:] = steps[i:] + rng.integers(-dt // 3, dt // 3 + 1, n - i)
    imu_t = t0 + np.cumsum(steps)
    m = draw(st.integers(0, 10) | st.integers(50, 300))
    span = max(int(imu_t[-1] - imu_t[0]) if n else 10 * NS, NS)
    odom_t = (imu_t[0] if n else t0) + np.sort(rng.integers(
        -span // 8, span + span // 8, m)).astype(np.int64)
    motion = draw(st.sampled_from(['ramp', 'ramp', 'stop', 'reverse', 'any']))
    wobble_m = draw(st.sampled_from([0.0, 0.01, 1.0]))
    x = np.linspace(-0.3 * length, 1.3 * length, m) + wobble_m * rng.standard_normal(m)
    if motion == 'stop' and m > 4:
        x[m // 3:2 * m // 3] = x[m // 3]
    elif motion == 'reverse' and m > 4:
        x[m // 2:] = x[m // 2] - (x[m // 2:] - x[m // 2])
    elif motion == 'any':
        x = np.array(draw(st.lists(floats_any, min_size=m, max_size=m)) if m <= 50 else
                     rng.standard_normal(m) * 1e3)
    v = np.gradient(x, odom_t / NS) if m > 1 and motion != 'any' else np.full(m, 1.0)
    signal = draw(st.sampled_from(['tone', 'tone', 'noise', 'const', 'any']))
    tt = np.arange(n) / fs
    if signal == 'tone':          # a bridge mode: A sin(pi x / L) sin(2 pi f t) on the deck
        f_hz = draw(st.floats(0.5, 0.45 * fs))
        xi = np.interp(imu_t, odom_t, x) if m else np.zeros(n)
        f = (9.81 + 1e-3 * np.where((xi >= 0) & (xi <= length), np.sin(np.pi * xi / length),
                                    0.0) * np.sin(2 * np.pi * f_hz * tt)
             + 1e-7 * rng.standard_normal(n))
    elif signal == 'noise':
        f = rng.standard_normal(n) * draw(st.sampled_from([1e-12, 1.0, 1e200]))
    elif signal == 'const':
        f = np.full(n, draw(floats_any))
    else:
        f = np.array(draw(st.lists(floats_any, min_size=n, max_size=n)) if n <= 50 else
                     rng.standard_normal(n))
    if n and draw(st.booleans()):
        f[rng.integers(0, n, 3)] = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e308]))
    return imu_t, f, odom_t, x, v, length


def estimate_all(passages, length):
    cfg = EstimatorConfig(bridge_length_m=length, modes=2)
    out = []
    for p in passages:
        try:
            out.append(estimate(p, cfg))
        except EstimatorError:
            out.append(None)
    return out


@pytest.mark.filterwarnings('ignore::RuntimeWarning')  # inf/nan arithmetic of the data
@FUZZ
@given(drives())
def test_offline_cutter_and_estimator_raise_only_our_errors(d):
    imu_t, f, odom_t, x, v, length = d
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        try:
            passages = extract_passages(imu_t, f, odom_t, x, v, bridge_length_m=length)
        except EstimatorError:
            return
        for p, r in zip(passages, estimate_all(passages, length)):
            assert p.status in ('complete', 'partial', 'rejected')
            if r is not None:
                assert isinstance(r, EstimationResult) and p.ok and not p.unusable
                for mode in r.modes:   # never a wrong shape as if right: finite, max |.| 1
                    s = np.asarray(mode.shape, dtype=float)
                    assert np.all(np.isfinite(s)) and np.max(np.abs(s)) == pytest.approx(1.0)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')  # inf/nan arithmetic of the data
@FUZZ
@given(drives(), st.lists(st.integers(1, 700), min_size=1, max_size=12))
def test_streaming_buffer_raises_only_our_errors_and_stays_usable(d, chunks):
    imu_t, f, odom_t, x, v, length = d
    buf = PassageBuffer(bridge_length_m=length, config=PassageConfig(max_margin_s=5.0))
    passages = []
    i = j = 0
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        for c in chunks * 8:
            if i >= imu_t.size and j >= odom_t.size:
                break
            k = c // 8 + 1
            odom_chunk = (odom_t[j:j + k], x[j:j + k], v[j:j + k])
            for add, args in ((buf.add_odom, odom_chunk), (buf.add_imu, (imu_t[i:i + c],
                                                                         f[i:i + c]))):
                try:
                    passages += add(*args)
                except EstimatorError:
                    pass              # the chunk is refused; the buffer must stay usable
            i, j = i + c, j + k
        passages += buf.finish()
        estimate_all(passages, length)
    assert [p.index for p in passages] == list(range(len(passages)))


@pytest.fixture(scope='module')
def small_bags(tmp_path_factory):
    """Two small valid drives (MCAP and sqlite3): 2 s of 200 Hz IMU across a 4 m bridge."""
    root = tmp_path_factory.mktemp('fuzz_bags')
    t = 5 * NS + np.arange(400) * (NS // 200)
    f = 9.81 + 1e-3 * np.sin(2 * np.pi * 12.0 * np.arange(400) / 200.0)
    ot = t[::10]
    x = np.linspace(-1.0, 6.0, ot.size)
    bags = {}
    for storage in ('mcap', 'sqlite3'):
        path = root / storage
        with db.DriveBagWriter(path, storage=storage, compress=False) as w:
            w.write_imu(t, f)
            w.write_odometry(ot, x, np.full(ot.size, 3.5))
        store = next(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
        bags[storage] = (path, store, store.read_bytes(), (path / 'metadata.yaml').read_bytes())
    return bags


def test_byte_flipped_bags_give_one_line_errors(small_bags):
    rng = np.random.default_rng(2024)
    codes = {}
    for k in range(200):
        storage = ('mcap', 'sqlite3')[k % 2]
        path, store, data, meta = small_bags[storage]
        buf = bytearray(data)
        target = 'meta' if k % 10 == 9 else 'store'
        if target == 'meta':
            buf = bytearray(meta)
        for _ in range(int(rng.integers(1, 9))):
            i = int(rng.integers(0, len(buf)))
            buf[i] ^= 1 << int(rng.integers(0, 8))
        if k % 7 == 3:                        # sometimes truncated as well
            buf = buf[:int(rng.integers(0, len(buf)))]
        (path / 'metadata.yaml').write_bytes(bytes(buf) if target == 'meta' else meta)
        store.write_bytes(bytes(buf) if target == 'store' else data)
        out, err = io.StringIO(), io.StringIO()
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            code = replay_cli.main([str(path), '--bridge-length', '4', '--reference', 'none'],
                                   stdout=out, stderr=err)
        text = err.getvalue()
        assert code in (0, 1, 2), (k, code, text)
        assert 'Traceback' not in text
        assert (code == 0) == (text == ''), (k, code, text)
        if code:
            lines = text.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith('replay: error: '), (k, text)
        codes[code] = codes.get(code, 0) + 1
    # the flips must reach the decoder, not only the file checks
    assert codes.get(2, 0) > 20, codes
    store.write_bytes(data)
