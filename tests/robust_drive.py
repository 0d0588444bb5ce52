"""
The closed-form drive shared by the robustness tests (``test_robust_*``).

The paper's case as a sum of ``A_n sin(n pi x / L) sin(w_n t)`` over three modes, a vehicle
line, gravity and white noise: a clean passage is known to give the three frequencies.
``tests/`` is on the import path (``pythonpath`` in ``pytest.ini``).
"""
import numpy as np

NS = 1_000_000_000
L = 30.0
FREQS = (3.83, 15.3, 34.4)
AMPS = (2.3e-3, 5e-5, 7e-6)
T0_NS = 1_700_000_000 * NS


def synthetic_drive(v=2.0, fs=1000.0, *, margin_m=5.0, odom_hz=50.0, seed=0,
                    gravity=9.81, noise=1e-5):
    """Return (imu_t_ns, imu_f, odom_t_ns, odom_x_m, odom_v_m_s) of one crossing."""
    rng = np.random.default_rng(seed)
    t = np.arange(-margin_m / v, (L + margin_m) / v, 1.0 / fs)
    x = v * t
    on = (x >= 0) & (x <= L)
    f = gravity + 4e-3 * np.sin(2 * np.pi * 2.075 * t + 0.3)
    for n, (fn, an) in enumerate(zip(FREQS, AMPS), start=1):
        f = f + an * np.where(on, np.sin(n * np.pi * x / L), 0.0) * np.sin(
            2 * np.pi * fn * t + rng.uniform(0, 2 * np.pi))
    f = f + noise * rng.standard_normal(t.size)
    t_ns = T0_NS + np.round((t - t[0]) * NS).astype(np.int64)
    step = max(1, int(round(fs / odom_hz)))
    k = np.arange(0, t.size, step)
    return t_ns, f, t_ns[k], x[k], np.full(k.size, v)
