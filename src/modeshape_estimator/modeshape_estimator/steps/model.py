"""
The step fit's model of one mode: baseband data, design and the inner refinement.

:class:`StepMode` holds one mode's demodulated wide-band component at baseband rate, the
band-pass ``G`` it was seen through, the B-spline basis of the shape in chainage, the
phase-drift basis in time and the kink projector; :meth:`StepMode.refine` fits the shape
and the drift for given step times with the complex step amplitudes eliminated (variable
projection). The physics and the search over step times are described in
:mod:`modeshape_estimator.events`.
"""
from typing import NamedTuple

import numpy as np
from scipy import fft as sp_fft, interpolate, special

from driveby_common.compiled import numba

from .kernel import fft_plan, g_rows, GOOD_MODEL, kink_basis, refine_kernel
from ..envelope import tracked_phase

__all__ = ['COMPILED', 'StepFit', 'StepMode', 'baseband_gain', 'spline_basis',
           'vehicle_transfer']

#: run :meth:`StepMode.refine` in the numba kernel where the FFT length is a power of two
#: (the numpy path is the same iteration, ~2x slower; kept for other lengths, a test holds
#: the two equal)
COMPILED = True


class StepFit(NamedTuple):
    """Fit of one mode for given step times."""

    coef: np.ndarray         # free B-spline coefficients of the shape
    drift: np.ndarray        # coefficients of the phase drift basis (rad)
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


def vehicle_transfer(f_hz, vehicle_hz, *, floor=0.1):
    """
    Sensor response of an undamped sprung mass to its contact point's displacement, per Hz.

    ``f^2 / (f^2 - f_v^2)`` (times ``(2 pi f_v)^2``, dropped: only ratios are used); the
    denominator is held at ``floor f_v^2`` or more near the vehicle's resonance (the pass
    bands stay clear of it).
    """
    f2 = np.asarray(f_hz, dtype=np.float64) ** 2
    fv2 = float(vehicle_hz) ** 2
    den = f2 - fv2
    den = np.where(np.abs(den) < floor * fv2, np.where(den < 0, -floor, floor) * fv2, den)
    return f2 / den


def baseband_gain(sos_gain_fn, carrier_hz, fs_b_hz, nfft):
    """Power gain of the band-pass at ``carrier + nu`` for the FFT frequencies ``nu``."""
    nu = np.fft.fftfreq(nfft, 1.0 / fs_b_hz)
    return np.asarray(sos_gain_fn(carrier_hz + nu), dtype=np.float64)


def _damped_step(jtj, jtr, d, lam):
    """
    Return the Levenberg-Marquardt step and the reduction its linear model predicts.

    ``(J^T J + lam D) delta = J^T r`` (numpy path of :func:`.kernel._damped_step`); None
    when the damped matrix is singular.
    """
    damped = jtj.copy()
    damped[np.diag_indices_from(damped)] += lam * d
    try:
        delta = np.linalg.solve(damped, jtr)
    except np.linalg.LinAlgError:
        return None
    return delta, float(delta @ (jtr + lam * d * delta))


class StepMode:
    """Baseband data and design of one mode."""

    def __init__(self, w, x_m, t_s, i0, i1, gain, length_m, knot_spacing_m, window,
                 supported_ends, drift_terms, fs_b_hz, half_width_hz, transients_s=(),
                 kinks=True, drift_knot_s=0.0, drift_start=None):
        self.w = np.asarray(w, dtype=complex)
        self.t = np.asarray(t_s, dtype=np.float64)
        self.n = self.w.size
        self.gain = gain
        self.rows = np.zeros(self.n, dtype=bool)
        self.rows[window[0]:window[1]] = True
        self.bm, self.knots, self.free = spline_basis(x_m, length_m, knot_spacing_m,
                                                      supported_ends=supported_ends)
        t0, t1 = self.t[i0], self.t[i1 - 1]
        u = np.clip(2.0 * (self.t - t0) / max(t1 - t0, 1e-12) - 1.0, -1.0, 1.0)
        if drift_knot_s > 0:
            # cubic B-spline in time (the constant left to the step amplitudes)
            nk = max(1, int(np.ceil((t1 - t0) / drift_knot_s)))
            inner = np.linspace(t0, t1, nk + 1)
            kn = np.r_[[t0] * 3, inner, [t1] * 3]
            tb = interpolate.BSpline.design_matrix(np.clip(self.t, t0, t1), kn, 3).toarray()
            self.pd = tb[:, 1:]
        else:
            self.pd = np.stack([np.polynomial.legendre.Legendre.basis(d)(u)
                                for d in range(1, drift_terms + 1)], axis=1)
        self.n_real = 4.0 * half_width_hz * (t1 - t0)
        self.a0 = np.zeros(self.pd.shape[1])
        if drift_start is not None and self.pd.shape[1]:
            on = slice(i0, i1)
            self.a0 = np.linalg.lstsq(self.pd[on], np.asarray(drift_start)[on], rcond=None)[0]
        self.fs_b, self.half_width = float(fs_b_hz), float(half_width_hz)
        self.i0, self.i1 = i0, i1
        # kinks: every vehicle entering or leaving the deck bends the quasi-static deflection
        # under the sensor (its influence line) with a kink, broadband: through the band an
        # impulse of its own complex amplitude (a band-limited impulse at the event; the
        # test vehicle's own entry and exit are fixed ones). Projected out of the data and
        # of every column (their amplitudes are free).
        self.fixed_kinks = tuple(float(t) for t in transients_s)
        self.kinks = kinks
        self._events = None
        self.u = self.uh = None
        self._gain_col = self.gain[:, None]
        self._steps = {}
        self._projectors, self._kink_cols, self._base = {}, {}, None
        self._autocorr = self._bm_rows = None
        self.h = None
        self._one = np.ones(self.n)
        #: columns the compiled refinement has put through ``G`` (its work, for benchmarks)
        self.g_columns = 0
        nfft = self.gain.size
        # the compiled refinement needs a radix-2 FFT length
        self.compiled = (COMPILED and numba is not None and nfft >= 2
                         and nfft & (nfft - 1) == 0)
        if self.compiled:
            self._plan = fft_plan(nfft)
            self.bm_c = np.ascontiguousarray(self.bm, dtype=np.float64)
            self.pd_c = np.ascontiguousarray(self.pd, dtype=np.float64)
            self._gain_rev = np.ascontiguousarray(self.gain[self._plan[0]] / nfft,
                                                  dtype=np.float64)
            self._r0 = int(np.argmax(self.rows)) if np.any(self.rows) else 0
            self._r1 = self._r0 + int(np.sum(self.rows))
            self._no_kinks = np.zeros((self._r1 - self._r0, 0), dtype=complex)
        self.wr = self.w[self.rows]
        self.use([])

    def G(self, cols):
        """Apply the band-pass at baseband (FFT with the exact gain, zero padded: no wrap)."""
        f = sp_fft.fft(cols, self.gain.size, axis=0)
        f *= self._gain_col
        return sp_fft.ifft(f, axis=0, overwrite_x=True)[:self.n]

    def use(self, events):
        """Set the kink columns for the step times ``events`` (projector and data)."""
        key = tuple(float(e) for e in events)
        if key == self._events:
            return
        self._events = key
        got = self._projectors.get(key)
        if got is None:
            # the constant and the band-limited unit steps at ``events`` (columns)
            got = self._projector(key) + (np.stack(
                [self._one] + self._cached(self._steps, key, self._make_steps), axis=1),)
            if len(self._projectors) < 256:
                self._projectors[key] = got
        self.u, self.uh, self.wr, self.h = got

    @staticmethod
    def _cached(cache, times, make):
        """
        Return the columns of ``times`` from ``cache``; the missing ones made in one call.

        ``make`` maps an array of times to one column each (2-D, a column per time); each
        column is the one the single time gives (elementwise the same operations).
        """
        new = [t for t in dict.fromkeys(times) if t not in cache]
        made = {}
        if new:
            cols = make(np.asarray(new, dtype=np.float64))
            made = {t: np.ascontiguousarray(cols[:, j]) for j, t in enumerate(new)}
            for t in new:
                if len(cache) < 4096:
                    cache[t] = made[t]
        return [cache[t] if t in cache else made[t] for t in times]

    def _make_steps(self, times):
        """
        Return the unit steps at ``times`` (columns) on the baseband grid, band-limited.

        ``1/2 + Si(pi fs_b (t - t_s)) / pi``: the continuous step seen through an ideal
        low-pass at the baseband Nyquist, which is what the band-pass ``G`` sees of it; a
        sampled sharp step would fold its ``1 / nu`` spectrum back into the band.
        """
        return 0.5 + special.sici(np.pi * self.fs_b * (self.t[:, None] - times))[0] / np.pi

    def _make_kinks(self, times):
        """
        Return ``G`` of the band-limited impulses at ``times`` on the fitted window.

        The impulse is the derivative of :meth:`_make_steps`' step per sample,
        ``sinc(fs_b (t - t_s))``.
        """
        imp = np.sinc(self.fs_b * (self.t[:, None] - times))
        if self.compiled:
            return g_rows(imp.astype(complex), self._gain_rev, self._plan[1], self._plan[2],
                          self._r0, self._r1, self._no_kinks, self._no_kinks)
        return self.G(imp)[self.rows]

    def _projector(self, key):
        """Orthonormal basis of the kink columns for step times ``key`` and the data off it."""
        times = list(self.fixed_kinks) + (list(key) if self.kinks else [])
        wr = self.w[self.rows]
        if not times:
            return None, None, wr
        eg = np.stack(self._cached(self._kink_cols, times, self._make_kinks), axis=1)
        u, uh, wp = kink_basis(eg, np.ascontiguousarray(wr))
        return (u, uh, wp) if u.shape[1] else (None, None, wr)

    def proj(self, x_rows):
        """Remove the span of the transient columns (rows of the fitted window)."""
        if self.u is None:
            return x_rows
        return x_rows - self.u @ (self.uh @ x_rows)

    def gr(self, cols):
        """``G`` of the columns on the fitted window, kinks projected out."""
        return self.proj(self.G(cols)[self.rows])

    def refine(self, events, fit, iters=30, tol=1e-9, compiled=None):
        """
        Levenberg-Marquardt on the shape and the drift, the steps eliminated (from ``fit``).

        For a given shape and drift the complex step amplitudes are linear: they are solved
        exactly at every trial (variable projection, Kaufman's Jacobian: the shape and drift
        columns projected off the span of the step columns). Joint steps on all parameters
        creep along the valley where the shape and the step amplitudes trade against each
        other; with the amplitudes eliminated the valley is gone (the shape's scale, now a
        null direction, is held by the damping and normalised at the end).

        Parameters
        ----------
        events : sequence of float
            Step times, s.
        fit : StepFit
            Start (its ``coef`` and ``drift``).
        iters : int
            Most Levenberg-Marquardt iterations.
        tol : float
            Stop when an iteration lowers the residual energy by less than this fraction.
        compiled : bool, optional
            Default (None): the numba kernel :func:`.kernel.refine_kernel` where the FFT
            length allows (:data:`COMPILED` at construction); False: the numpy path (the same
            iteration).

        Returns
        -------
        StepFit
            Shape coefficients scaled to a peak of 1, the drift, the step amplitudes, the
            residual energy and the complex residual (zero outside the window).

        """
        self.use(events)
        h = self.h
        c = np.array(fit.coef, dtype=np.float64)
        a = np.array(fit.drift, dtype=np.float64)
        if self.compiled and (compiled is None or compiled):
            # the kink basis and the data off it are contiguous (kernel.kink_basis)
            u, uh = (self._no_kinks, self._no_kinks) if self.u is None else (self.u, self.uh)
            c, a, q, rss, r, n_cols = refine_kernel(
                c, a, self.wr, h, self.bm_c, self.pd_c, self._gain_rev, self._plan[1],
                self._plan[2], self._r0, self._r1, u, uh, int(iters), float(tol))
            self.g_columns += int(n_cols)
        else:
            c, a, q, rss, r = self._refine_numpy(h, c, a, iters, tol)
        full = np.zeros(self.n, dtype=complex)
        if self.compiled:
            full[self._r0:self._r1] = r         # the window's rows (contiguous)
        else:
            full[self.rows] = r
        # scale: shape peak 1 (the shape / amplitude split is free)
        s = float(np.abs(c).max(initial=0.0)) or 1.0
        return StepFit(c / s, a, q * s, float(rss), full)

    def _state(self, h, c, a):
        """
        Residual for shape ``c`` and drift ``a``, the step amplitudes solved exactly.

        Returns (rss, residual, q, (aq, P), phi, ph): ``aq P`` projects on the span of the
        step columns aq (P = gram^-1 aq^H, or qq^H with aq = qq R when the Gram matrix is
        not positive definite).
        """
        ph = np.exp(1j * (self.pd @ a)) if a.size else np.ones(self.n)
        phi = self.bm @ c
        aq = self.gr((phi * ph)[:, None] * h)
        aqh = aq.conj().T
        wr = self.wr
        try:
            # the few step columns' Gram matrix (positive definite: else QR below)
            gram = aqh @ aq
            np.linalg.cholesky(gram)
            pm = np.linalg.solve(gram, aqh)
            q = pm @ wr
            r = wr - aq @ q
            basis = (aq, pm)
        except np.linalg.LinAlgError:
            qq, rq = np.linalg.qr(aq)
            coef = qq.conj().T @ wr
            q = np.linalg.lstsq(rq, coef, rcond=None)[0]
            r = wr - qq @ coef
            basis = (qq, qq.conj().T)
        return float(np.vdot(r, r).real), r, q, basis, phi, ph

    def _refine_numpy(self, h, c, a, iters, tol):
        """Numpy path of :meth:`refine`; returns (c, a, q, rss, residual on the window)."""
        nc = c.size
        rss, r, q, qq, phi, ph = self._state(h, c, a)
        lam, nu_lam = 1e-3, 2.0
        for _ in range(iters):
            big_q = (h @ q) * ph
            jac = self.gr(np.concatenate([self.bm * big_q[:, None],
                                          1j * (phi * big_q)[:, None] * self.pd], axis=1))
            jac = jac - qq[0] @ (qq[1] @ jac)
            jh = jac.conj().T               # real parameters: Re(J^H J), Re(J^H r)
            jtj = (jh @ jac).real
            jtr = (jh @ r).real
            d = np.diag(jtj).copy()
            d[d <= 0] = 1.0
            improved, rho = False, 0.0
            for _ in range(8):
                step = _damped_step(jtj, jtr, d, lam)
                if step is None:
                    lam *= nu_lam
                    nu_lam *= 2.0
                    continue
                delta, pred = step
                # reduction the linear model predicts: below the tolerance, no trial of
                # this or a larger damping can lower the residual by more
                if not pred > tol * rss:
                    break
                c1, a1 = c + delta[:nc], a + delta[nc:]
                got = self._state(h, c1, a1)
                if got[0] < rss:
                    # gain ratio against the linear model's prediction (Nielsen's update)
                    rho = (rss - got[0]) / pred if pred > 0 else 1.0
                    improved = rss - got[0] > tol * rss
                    c, a = c1, a1
                    rss, r, q, qq, phi, ph = got
                    lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-9)
                    nu_lam = 2.0
                    break
                lam *= nu_lam
                nu_lam *= 2.0
            if not improved:
                break
            if rho < GOOD_MODEL:
                continue
            # the linear model predicted this step well: the next step predicted with this
            # Jacobian from the new residual; below the tolerance the fit has converged (no
            # new Jacobian for the last iteration)
            step = _damped_step(jtj, (jh @ r).real, d, lam)
            if step is not None and not step[1] > tol * rss:
                break
        return c, a, q, rss, r

    def starts(self, events, max_combos=16):
        """
        Return starting points that differ in the sign of the shape in each segment.

        A step whose new amplitude nearly cancels the old one turns the measured phase by
        about pi, which a start from the tracked phase takes for a node of the shape; the
        sign of each segment after a step is therefore tried both ways.
        """
        self.use(events)
        n = self.n
        if self._base is None:
            # the data demodulated by its own tracked phase (the same for every start)
            self._base = np.real(self.w * np.exp(-1j * tracked_phase(
                self.w, np.zeros(n), self.fs_b, self.half_width, self.i0, self.i1)))
        base = self._base
        seg = np.searchsorted(np.asarray(sorted(events)), self.t, side='right')
        k = len(events)
        combos = [np.array([1.0] + [1.0 - 2.0 * ((j >> b) & 1) for b in range(k)])
                  for j in range(min(2 ** k, max_combos))]
        if self._bm_rows is None:
            # the shape basis on the window is the same for every call: its pseudo-inverse
            # once (the least-squares solution of every right-hand side)
            self._bm_rows = np.linalg.pinv(self.bm[self.rows])
        # one least-squares solve for every sign pattern (one right-hand side each)
        rhs = (base[:, None] * np.stack(combos, axis=1)[seg])[self.rows]
        coef = self._bm_rows @ rhs
        return [StepFit(coef[:, j], self.a0.copy(), None, 0.0, None)
                for j in range(len(combos))]

    def best_fit(self, events, fits=(), max_combos=16, iters=30, keep=2, screen=3,
                 tol=1e-9):
        """
        Return the best of the sign starts and the given fits, each refined jointly.

        Every start is refined for ``screen`` iterations first; only the ``keep`` lowest
        residuals are refined to convergence (a wrong sign pattern stays far off).
        """
        tried = [self.refine(events, st, iters=screen)
                 for st in list(self.starts(events, max_combos)) + list(fits)]
        tried.sort(key=lambda f: f.rss)
        best = None
        for f in tried[:keep]:
            f = self.refine(events, f, iters=iters, tol=tol)
            if best is None or f.rss < best.rss:
                best = f
        return best

    def scores(self, fit, cand_s):
        """
        Residual energy removed by one more step at each candidate time (linear).

        For the column ``g_c = G[b H(t - t_c)]`` (``b`` the current model before the
        filter): ``|g_c^H r|^2 / |g_c|^2``. ``G`` is a convolution with a real gain, so
        ``g_c^H r = sum_{t >= t_c} conj(b) G[r]`` (a cumulative sum) and ``|g_c|^2`` is the
        quadratic form of ``b`` over ``t >= t_c`` with the autocorrelation ``k`` of
        ``G``'s impulse response (short: the band's settling time; its real part only,
        exact for a gain symmetric about the carrier). A ranking of the candidates only:
        the kink columns are left out and each chosen time is searched with full fits.
        """
        ph = np.exp(1j * (self.pd @ fit.drift))
        b = (self.bm @ fit.coef) * ph * self.rows
        gr = self.G(fit.residual[:, None])[:, 0]
        num = np.cumsum((np.conj(b) * gr)[::-1])[::-1]
        if self._autocorr is None:
            k = np.real(np.fft.ifft(self.gain ** 2))
            m = min(self.n - 1, int(np.searchsorted(-np.abs(k[:self.n // 2]),
                                                    -1e-6 * abs(k[0]), side='right')) + 1)
            self._autocorr = k[:m + 1]
        k = self._autocorr
        m = k.size - 1
        # cross[i] = sum over lags 1..m of k[lag] b[i + lag] (b zero past its end)
        cross = np.zeros(self.n, dtype=complex)
        if m:
            cross[:-1] = np.convolve(b, k[:0:-1])[m:m + self.n - 1]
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
