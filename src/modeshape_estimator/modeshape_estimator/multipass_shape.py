"""
Signed mode shapes from the chainage cross-spectral matrix of many passages.

The RMS across passages gives ``|phi|``; the leading eigenvector of the coherence (the
lags over which the random amplitude stays correlated) gives the signs, the node rule
imposes a sign change at every deep interior minimum, and the band-pass smear's bias
``eps^2 phi'^2`` is removed from the power (:mod:`.multipass` describes the algorithm).
"""
import math

import numpy as np
from scipy import signal

__all__ = ['smear_width_m']


def _lag_bins(g, cfg, bin_m):
    """Largest lag (bins) with coherence >= min_coherence, contiguous from lag 1."""
    d = np.sqrt(np.maximum(np.real(np.diag(g)), 0.0))
    max_lag = max(1, int(math.floor(cfg.max_lag_m / bin_m + 1e-9)))
    lag = 0
    for m in range(1, min(max_lag, g.shape[0] - 1) + 1):
        num = abs(np.sum(np.diagonal(g, m)))
        den = float(np.sum(d[:-m] * d[m:]))
        if den <= 0 or num / den < cfg.min_coherence:
            break
        lag = m
    return lag


def _shape_from_g(g, lag, normalised=True):
    """
    Signed shape on the bins from the cross-spectral matrix (RMS and Perron signs).

    ``G_kl = phi_k phi_l R_kl``, ``R`` the correlation of the random amplitude between the
    instants the sensor passes ``x_k`` and ``x_l``; the vote matrix is ``Re G`` (or the
    coherence ``Re G_kl / sqrt(G_kk G_ll)``, equal votes) kept for ``|k - l| <= lag``,
    the lags over which ``R`` stays positive (band-limited, it swings negative about
    ``1 / (2 B)`` away, B the pass band's half-width; ``_lag_bins`` stops before).
    """
    rms = np.sqrt(np.maximum(np.real(np.diag(g)), 0.0))
    h = np.real(g).copy()
    if normalised:
        d = np.where(rms > 0, rms, 1.0)
        h = h / np.outer(d, d)
    k = np.arange(h.shape[0])
    h[np.abs(k[:, None] - k[None, :]) > max(lag, 1)] = 0.0
    vals, vecs = np.linalg.eigh(h)
    v = vecs[:, -1]
    sign = np.where(v >= 0, 1.0, -1.0)
    return sign * rms


def _node_signs(signed, rms, depth):
    """
    Impose a sign change at every deep interior minimum of ``rms`` (a node).

    The coherence vote cannot bridge a node when the modal amplitude decorrelates faster
    than the sensor crosses the low-amplitude region around it (mode 3 of the damped paper
    bridge: correlation time ``1 / (zeta w)`` ~ 0.12 s, i.e. 0.25 m at 2 m/s, while the
    band-pass smear holds the RMS near its floor over about +/- 0.5 m). A real mode shape
    crosses zero at an interior node unless ``phi = phi' = 0`` there (a symmetric mode at
    a pier, recognised by its U-shaped minimum: :func:`_double_zero`), so an interior
    minimum of the RMS at most ``depth`` times the largest value on each side of it (with
    a lobe of that height between it and the previous node) is taken as a node. When
    there is one, each lobe between nodes gets one sign, alternating at the nodes, the
    first lobe that of the vote's majority there (weighted by ``rms``); with none the
    vote's signs are returned unchanged.
    """
    n = rms.size
    if depth <= 0 or n < 5:
        return signed
    peak = float(np.max(rms))
    if not peak > 0:
        return signed
    minima, _ = signal.find_peaks(-rms)
    nodes = []
    for i in minima:
        left = float(np.max(rms[:i])) if not nodes else float(np.max(rms[nodes[-1]:i + 1]))
        right = float(np.max(rms[i:]))
        if rms[i] > depth * min(left, right) or _double_zero(rms, i, min(left, right)):
            continue
        if nodes and left * depth < max(rms[i], rms[nodes[-1]]):
            # no lobe between this minimum and the previous node: keep the deeper one
            if rms[i] < rms[nodes[-1]]:
                nodes[-1] = int(i)
            continue
        nodes.append(int(i))
    if not nodes:
        return signed
    edges = [0] + [i + 1 for i in nodes] + [n]
    vote = np.sign(signed)
    first = np.sum(vote[edges[0]:edges[1]] * rms[edges[0]:edges[1]])
    sign = 1.0 if first >= 0 else -1.0
    out = np.empty(n)
    for a, b in zip(edges[:-1], edges[1:]):
        out[a:b] = sign * rms[a:b]
        sign = -sign
    return out


def _double_zero(rms, i, lobe):
    """
    Whether the minimum of ``rms`` at ``i`` is a U (double zero) rather than a V (node).

    A symmetric mode of a continuous bridge touches zero at a pier with zero slope
    (``phi = phi' = 0``) and keeps its sign. Near a simple zero ``|phi|`` grows linearly,
    near a double zero quadratically: the distances from the minimum at which ``rms``
    reaches 0.25 and 0.5 of the smaller lobe have the ratio 0.48 for a sine (0.5 for a
    V) and 0.71 for a U; above 0.6 (on both sides) it is a U.
    """
    ratios = []
    for side in (rms[i::-1], rms[i:]):
        d = []
        for level in (0.25 * lobe, 0.5 * lobe):
            above = np.flatnonzero(side >= level)
            if not above.size or above[0] == 0:
                return False
            j = int(above[0])             # first bin at or above; interpolate the crossing
            d.append(j - 1 + (level - side[j - 1]) / (side[j] - side[j - 1]))
        if d[1] < 2.0:
            return False
        ratios.append(d[0] / d[1])
    return min(ratios) > 0.6


def smear_width_m(sos, spectrum, fs_hz, lo_hz, hi_hz, speed_m_s):
    """
    Chainage scale ``eps`` of the band-pass smear of a moving sensor's component.

    The sensor reads ``phi(x(t)) q(t)``; a zero-phase filter ``h`` gives
    ``phi (h * q) - v phi' ((s h) * q) + ...`` (``x(t - s) = x(t) - v s``), and for an even
    ``h`` the two terms are uncorrelated, so the mean power is
    ``E|h*q|^2 (phi^2 + eps^2 phi'^2)`` with
    ``eps^2 = v^2 int |H'|^2 S df / (4 pi^2 int |H|^2 S df)``, ``H`` the zero-phase response
    and ``S`` the power spectrum of the record around the band (``spectrum``: the
    passage-averaged amplitude spectrum). Where the modal peak is narrow against the pass
    band (``H`` flat across it) ``eps`` is small; where the modal band is wider than the
    pass band (mode 3 of the damped paper bridge) the smear floors the RMS at nodes and
    ends at about ``eps |phi'|``.
    """
    width = hi_hz - lo_hz
    f = np.asarray(spectrum.freq_hz)
    sel = (f > lo_hz - width) & (f < hi_hz + width) & (f > 0)
    if np.count_nonzero(sel) < 8:
        return 0.0
    fs = f[sel]
    s_f = np.asarray(spectrum.amplitude)[sel] ** 2
    _, h = signal.sosfreqz(sos, worN=fs, fs=float(fs_hz))
    h2 = np.abs(h) ** 2                      # forward-backward: zero phase, |H|^2
    dh = np.gradient(h2, fs)
    num = float(np.sum(dh ** 2 * s_f))
    den = float(np.sum(h2 ** 2 * s_f))
    if not den > 0:
        return 0.0
    return float(speed_m_s * math.sqrt(num / den) / (2.0 * math.pi))


def _smear_corrected(signed, bins_m, eps_m, iterations=3):
    """Remove ``eps^2 phi'^2`` from the power of a signed RMS shape (``smear_width_m``)."""
    if not eps_m > 0:
        return signed
    power = signed ** 2
    cur = signed
    for _ in range(iterations):
        d = np.gradient(cur, bins_m)
        cur = np.sign(signed) * np.sqrt(np.maximum(power - (eps_m * d) ** 2, 0.0))
    return cur


def _to_grid(bins_m, values, positions):
    return np.interp(positions, bins_m, values)
