"""
Amplitude steps of the bridge's free vibration: other vehicles entering or leaving the deck.

Physics
-------
At the bridge frequency of mode ``n`` the test vehicle sees ``phi(x(t)) Q(t)``: the real,
smooth mode shape under the sensor times the complex modal amplitude ``Q`` of the free
vibration (all vehicles' contributions). A vehicle entering or leaving the deck adds free
vibration of its own amplitude and phase, so ``Q`` is piecewise constant (up to a slow
phase drift: the vehicles' mass loading shifts the frequency while they cross), with
steps at the same instants for every mode. The paper's envelope ``|z| = |phi| |Q|`` then
follows the shape only between the steps.

Model and fit (:func:`fit_steps`)
---------------------------------
The demodulated analytic signal of the component in a *wide* band (half-width ``B_w``,
several times the shape's band: the steps are smeared over ``~1 / B_w`` only) at baseband
rate, ``w(t)``, is modelled as ``G[phi(x(t)) Q(t)]`` with ``G`` the band-pass seen at
baseband (its exact power gain ``|H(f_c + nu)|^2``, applied by FFT), ``phi`` a cubic
B-spline in chainage whose knots are ``v / B`` apart (``B`` the shape's own band: the
shape is smoother than the wide band resolves, so a step cannot be mistaken for a change
of shape; zero at supported ends), ``Q(t) = exp(i p(t)) sum_k q_k H(t - t_k)`` (``p`` a
cubic Legendre drift of the phase over the crossing, ``q_k`` complex). For given step
times the fit is bilinear (alternating least squares: ``q`` and the drift for a given
shape, the shape for a given ``Q``). The steps are found jointly over the modes (one
vehicle changes all modes at once) by greedy selection: the candidate time that most
reduces the residuals (linear score), refitted, accepted while the Bayesian information
criterion improves (``sum_m n_m log(RSS_m / RSS'_m) > (2 M + 1) log(sum n_m)``, ``n_m``
the number of independent real samples ``4 B_w T``, ``M`` modes, one shared time and a
complex step per mode).

Status: experimental (``EstimatorConfig.amplitude_steps``, off by default). Measured on
``paper_traffic`` seeds 0-5 (``tests/test_accuracy_paper.py``): the exits are found within
~0.05 s and the paper measure rises from median 0.981 to 0.9985 (8 of 18 >= 0.999). Known
limits: a step whose new amplitude nearly cancels the old one looks like a node (seed 1,
mode 1: 0.62), steps closer than ``1 / B_w`` are not separated, and a sharp step of a
strong mode spreads into the wide band of a weak one, which the per-mode model does not
hold: on a closed-form record with one sharp step in all three modes (equal amplitudes)
mode 3 comes out wrong (0.37, extra steps). The demodulation uses the tracked phase
(:func:`~modeshape_estimator.envelope.tracked_phase`), which smooths the phase turn of a
step over the shape's band; a plain linear carrier fits the closed-form step better but
the simulated traffic worse (median 0.993).
"""
from typing import NamedTuple

import numpy as np
from scipy import interpolate

from .envelope import tracked_phase

__all__ = ['StepFit', 'baseband_gain', 'fit_steps', 'spline_basis']


class StepFit(NamedTuple):
    """Fit of one mode for given step times."""

    coef: np.ndarray         # free B-spline coefficients of the shape
    drift: np.ndarray        # Legendre coefficients of the phase drift (rad)
    steps: np.ndarray        # complex q_k (first: before the first step)
    rss: float               # residual energy over the fitted window
    residual: np.ndarray     # complex residual (zero outside the window)


def spline_basis(x_m, length_m, knot_spacing_m, *, supported_ends=True):
    """Cubic B-spline basis in chainage (zero off the bridge); returns (basis, knots, free)."""
    n_int = max(2, int(np.ceil(length_m / knot_spacing_m)))
    inner = np.linspace(0.0, length_m, n_int + 1)
    knots = np.r_[[0.0] * 3, inner, [length_m] * 3]
    nb = knots.size - 4
    x = np.asarray(x_m, dtype=np.float64)
    on = (x >= 0.0) & (x <= length_m)
    basis = np.zeros((x.size, nb))
    if np.any(on):
        basis[on] = interpolate.BSpline.design_matrix(x[on], knots, 3).toarray()
    free = np.arange(1, nb - 1) if supported_ends else np.arange(nb)
    return basis[:, free], knots, free


def baseband_gain(sos_gain_fn, carrier_hz, fs_b_hz, nfft):
    """Power gain of the band-pass at ``carrier + nu`` for the FFT frequencies ``nu``."""
    nu = np.fft.fftfreq(nfft, 1.0 / fs_b_hz)
    return np.asarray(sos_gain_fn(carrier_hz + nu), dtype=np.float64)


class _Mode:
    """Baseband data and design of one mode."""

    def __init__(self, w, x_m, t_s, i0, i1, gain, length_m, knot_spacing_m, window,
                 supported_ends, drift_terms, fs_b_hz, half_width_hz):
        self.w = np.asarray(w, dtype=complex)
        self.t = np.asarray(t_s, dtype=np.float64)
        self.n = self.w.size
        self.gain = gain
        self.rows = np.zeros(self.n, dtype=bool)
        self.rows[window[0]:window[1]] = True
        self.wr = self.w[self.rows]
        self.bm, self.knots, self.free = spline_basis(x_m, length_m, knot_spacing_m,
                                                      supported_ends=supported_ends)
        t0, t1 = self.t[i0], self.t[i1 - 1]
        u = np.clip(2.0 * (self.t - t0) / max(t1 - t0, 1e-12) - 1.0, -1.0, 1.0)
        self.pd = np.stack([np.polynomial.legendre.Legendre.basis(d)(u)
                            for d in range(1, drift_terms + 1)], axis=1)
        self.n_real = 4.0 * half_width_hz * (t1 - t0)
        self.fs_b, self.half_width = float(fs_b_hz), float(half_width_hz)
        self.i0, self.i1 = i0, i1

    def step(self, t_s):
        """Return the unit step at ``t_s`` on the grid (the straddling sample takes its part)."""
        dt = self.t[1] - self.t[0]
        return np.clip((self.t - t_s) / dt + 0.5, 0.0, 1.0)

    def G(self, cols):
        f = np.fft.fft(cols, self.gain.size, axis=0) * self.gain[:, None]
        return np.fft.ifft(f, axis=0)[:self.n]

    def solve(self, events, start=None, iters=15):
        """Alternating least squares for given step times (warm start ``start``)."""
        n = self.n
        h = np.stack([np.ones(n)] + [self.step(te) for te in events], axis=1)
        if start is None:
            # start from the envelope with the measured phase (signs through the nodes)
            ref = np.real(self.w * np.exp(-1j * tracked_phase(
                self.w, np.zeros(self.n), self.fs_b, self.half_width, self.i0, self.i1)))
            c = np.linalg.lstsq(self.bm[self.rows], ref[self.rows], rcond=None)[0]
            a = np.zeros(self.pd.shape[1])
        else:
            c, a = start.coef, start.drift
        prev = None
        for _ in range(iters):
            ph = np.exp(1j * (self.pd @ a))
            phi = self.bm @ c
            q = np.linalg.lstsq(self.G((phi * ph)[:, None] * h)[self.rows], self.wr,
                                rcond=None)[0]
            big_q = (h @ q) * ph
            ac = self.G(self.bm * big_q[:, None])[self.rows]
            c = np.linalg.lstsq(np.vstack([ac.real, ac.imag]),
                                np.r_[self.wr.real, self.wr.imag], rcond=None)[0]
            prod = (self.bm @ c) * big_q
            r = (self.w - self.G(prod[:, None])[:, 0]) * self.rows
            if self.pd.shape[1]:
                jac = self.G(1j * prod[:, None] * self.pd)[self.rows]
                rr = r[self.rows]
                a = a + np.linalg.lstsq(np.vstack([jac.real, jac.imag]),
                                        np.r_[rr.real, rr.imag], rcond=None)[0]
            rss = float(np.sum(np.abs(r) ** 2))
            if prev is not None and abs(prev - rss) <= 1e-6 * prev:
                break
            prev = rss
        return StepFit(c, a, q, rss, r)

    def scores(self, fit, cand_s):
        """
        Residual energy removed by one more step at each candidate time (linear).

        For the column ``g_c = G[b H(t - t_c)]`` (``b`` the current model before the
        filter): ``|g_c^H r|^2 / |g_c|^2``. ``G`` is a convolution with a real gain, so
        ``g_c^H r = sum_{t >= t_c} conj(b) G[r]`` (a cumulative sum) and ``|g_c|^2`` is the
        quadratic form of ``b`` over ``t >= t_c`` with the autocorrelation ``k`` of
        ``G``'s impulse response (short: the band's settling time).
        """
        ph = np.exp(1j * (self.pd @ fit.drift))
        b = (self.bm @ fit.coef) * ph * self.rows
        gr = self.G(fit.residual[:, None])[:, 0]
        num = np.cumsum((np.conj(b) * gr)[::-1])[::-1]
        k = np.real(np.fft.ifft(self.gain ** 2))
        m = min(self.n - 1, int(np.searchsorted(-np.abs(k[:self.n // 2]),
                                                -1e-6 * abs(k[0]), side='right')) + 1)
        cross = np.zeros(self.n, dtype=complex)
        for lag in range(1, m + 1):
            cross[:-lag] += k[lag] * b[lag:]
        diag = k[0] * np.abs(b) ** 2 + 2.0 * np.real(np.conj(b) * cross)
        den = np.cumsum(diag[::-1])[::-1]
        idx = np.clip(np.searchsorted(self.t, np.asarray(cand_s), side='left'), 0, self.n - 1)
        return np.abs(num[idx]) ** 2 / np.maximum(den[idx], 1e-300)

    def shape_at(self, fit, x_m):
        """Return the fitted shape at chainages ``x_m``."""
        full = np.zeros(self.knots.size - 4)
        full[self.free] = fit.coef
        x = np.clip(np.asarray(x_m, dtype=np.float64), self.knots[0], self.knots[-1])
        return interpolate.BSpline(self.knots, full, 3)(x)


def fit_steps(modes, *, candidates_s, min_separation_s, max_steps=8, final_iters=60):
    """
    Joint greedy step selection over the modes (see the module notes).

    Parameters
    ----------
    modes : list of dict
        Keyword arguments of :class:`_Mode` per mode.
    candidates_s : ndarray
        Candidate step times (s, on the modes' common clock).
    min_separation_s : float
        Smallest spacing of two steps.
    max_steps : int
        Upper bound of the number of steps.
    final_iters : int
        Iterations of the final fit.

    Returns
    -------
    (tuple of step times, list of (_Mode, StepFit))

    """
    ms = [_Mode(**m) for m in modes]
    fits = [m.solve([]) for m in ms]
    n_tot = sum(m.n_real for m in ms)
    penalty = (2 * len(ms) + 1) * np.log(max(n_tot, 2.0))
    events = []
    cand = np.asarray(candidates_s, dtype=np.float64)
    for _ in range(max_steps):
        ok = np.ones(cand.size, dtype=bool)
        for e in events:
            ok &= np.abs(cand - e) >= min_separation_s
        if not np.any(ok):
            break
        c = cand[ok]
        gain = np.zeros(c.size)
        for m, f in zip(ms, fits):
            if f.rss > 0:
                left = np.maximum(f.rss - m.scores(f, c), 1e-12 * f.rss)
                gain += m.n_real * np.log(f.rss / left)
        best = float(c[int(np.argmax(gain))])

        def joint(tk):
            tr = [m.solve(sorted(events + [tk]), start=f) for m, f in zip(ms, fits)]
            return sum(m.n_real * np.log(f.rss / max(g.rss, 1e-300))
                       for m, f, g in zip(ms, fits, tr) if f.rss > 0), tr

        # refine the time between the candidates (parabola through three trials)
        h = float(cand[1] - cand[0]) if cand.size > 1 else 0.0
        g0, trial = joint(best)
        tk = best
        if h > 0:
            gm, _ = joint(best - h)
            gp, _ = joint(best + h)
            den = gm - 2.0 * g0 + gp
            if den < 0:
                off = float(np.clip(0.5 * (gm - gp) / den, -1.0, 1.0)) * h
                g1, tr1 = joint(best + off)
                if g1 > g0:
                    g0, trial, tk = g1, tr1, best + off
        trial_events = sorted(events + [tk])
        real_gain = g0
        if not real_gain > penalty:
            break
        events, fits = trial_events, trial
    if events:
        # alternating least squares creeps along the shape / amplitude trade-off: converge
        # the final fit from a fresh start
        fits = [m.solve(events, iters=final_iters) for m in ms]
    return tuple(events), list(zip(ms, fits))
