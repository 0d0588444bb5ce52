"""
Many-passage combiner against a closed form (issue 9).

Synthetic passages ``a_p(t) = phi(x(t)) q_p(t) + n_p(t)``: ``q_p`` a random narrow-band
process (a damped oscillator of natural frequency ``F_HZ`` and damping ratio ``zeta``
driven by white noise, started in its stationary state), the same ``phi`` in every
passage, independent white noise ``n_p``, a sensor crossing a 30 m bridge at 2 m/s. Then
``E |w(x)|^2 ~ phi(x)^2`` and the combiner (:func:`multipass.combine_passages`) must give
the signed shape (paper measure against ``phi``) with no node, one node and two nodes,
and its smear correction must bring ``|phi|`` at a node down to the level the passage
count allows.
"""
import numpy as np
import pytest
from scipy import signal

from modeshape_estimator.multipass import combine_passages, MultiPassConfig
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.reference import paper_mac

L_M = 30.0
SPEED = 2.0
FS = 200.0
F_HZ = 10.0
MARGIN_S = 3.0


def _oscillator_noise(rng, n, zeta, spin=4000):
    """Stationary response of a damped oscillator to white noise (unit variance)."""
    w = 2.0 * np.pi * F_HZ
    wd = w * np.sqrt(1.0 - zeta ** 2)
    r = np.exp(-zeta * w / FS)
    a = [1.0, -2.0 * r * np.cos(wd / FS), r * r]
    x = signal.lfilter([1.0], a, rng.standard_normal(n + spin))[spin:]
    return x / np.std(x)


def _passages(shape, n_pass, zeta, noise_rms, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, L_M / SPEED + 2 * MARGIN_S, 1.0 / FS)
    x = SPEED * (t - MARGIN_S)
    on = (x >= 0) & (x <= L_M)
    phi = np.where(on, shape(np.clip(x, 0.0, L_M)), 0.0)
    t_ns = np.round(t * 1e9).astype(np.int64)
    out = []
    for _ in range(n_pass):
        acc = phi * _oscillator_noise(rng, t.size, zeta)
        acc = acc + noise_rms * rng.standard_normal(t.size)
        found = [p for p in extract_passages(t_ns, acc, t_ns, x, np.full(t.size, SPEED),
                                             bridge_length_m=L_M) if p.ok]
        assert len(found) == 1
        out.append(found[0])
    return out


def _combine(passages, **kw):
    cfg = MultiPassConfig(modes=1, frequencies_hz=(F_HZ,), vehicle_frequency_hz=0.7,
                          bootstrap=0, **kw)
    return combine_passages(passages, cfg).modes[0]


GRID = np.linspace(0.0, L_M, 21)


@pytest.mark.parametrize('n_half_waves, zeta', [(1, 0.02), (2, 0.02), (3, 0.02), (3, 0.06)])
def test_signed_shape_with_nodes(n_half_waves, zeta):
    """No node / one node / two nodes; 2 % and 6 % damping (6 %: 0.27 s correlation)."""
    def shape(x):
        return np.sin(n_half_waves * np.pi * x / L_M)
    ps = _passages(shape, 40, zeta, 0.05, seed=n_half_waves)
    m = _combine(ps)
    truth = shape(GRID)
    # 40 passages: the sampling error of the RMS is about 0.5 / sqrt(40 x correlated
    # samples) ~ 0.05-0.1 of |phi| per grid point, i.e. 1 - measure ~ 0.5 x 0.1^2
    assert paper_mac(m.shape, truth) >= 0.99, (m.shape, truth)
    # every sign right where |phi| >= 0.3
    big = np.abs(truth) >= 0.3
    assert np.all(np.sign(m.shape)[big] * np.sign(truth)[big] * np.sign(
        np.dot(m.shape, truth)) > 0)


def test_node_rule_where_the_coherence_vote_cannot_bridge_the_nodes():
    """6 % damping, two nodes: the vote alone leaves the middle lobe unflipped (~1/3)."""
    def shape(x):
        return np.sin(3.0 * np.pi * x / L_M)
    ps = _passages(shape, 40, 0.06, 0.05, seed=3)
    assert paper_mac(_combine(ps, node_depth=0.0).shape, shape(GRID)) < 0.6
    assert paper_mac(_combine(ps).shape, shape(GRID)) >= 0.99


def test_smear_correction_brings_the_node_down():
    """
    Modal band (6 % at 10 Hz: half-power half-width 0.6 Hz) as wide as the pass band.

    The band-pass smears the moving sensor's ``phi(x(t)) q(t)`` over ``eps`` (about 0.3 m
    here), which floors the RMS at the node at ``eps |phi'|`` (~0.06 of the peak for
    ``sin(2 pi x / L)``); the correction removes ``eps^2 phi'^2`` from the power.
    """
    def shape(x):
        return np.sin(2.0 * np.pi * x / L_M)
    ps = _passages(shape, 60, 0.06, 0.0, seed=11)
    raw = _combine(ps, smear_correction=False)
    fixed = _combine(ps)
    pos = np.asarray(raw.positions_m)
    node = int(np.argmin(np.abs(pos - 15.0)))
    print('node |phi|: raw', raw.shape[node], 'corrected', fixed.shape[node])
    assert abs(raw.shape[node]) > 0.04
    assert abs(fixed.shape[node]) < 0.5 * abs(raw.shape[node])
    assert paper_mac(fixed.shape, shape(pos)) >= paper_mac(raw.shape, shape(pos)) - 1e-4


def test_node_rule_keeps_the_sign_at_a_double_zero():
    """A U-shaped zero (phi = phi' = 0, a symmetric mode at a pier) is not a node."""
    def shape(x):
        return np.sin(2.0 * np.pi * x / L_M) ** 2
    ps = _passages(shape, 40, 0.06, 0.05, seed=5)
    m = _combine(ps)
    assert paper_mac(m.shape, shape(GRID)) >= 0.99
