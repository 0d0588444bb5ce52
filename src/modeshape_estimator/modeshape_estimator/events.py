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
follows the shape only between the steps. At the same instant the vehicle's influence line
under the sensor (the quasi-static deflection it causes there) ends with a kink, which is
broadband: in every band it is an impulse of its own complex amplitude. Left out of the
model, that impulse costs mode 1 up to 0.3 % of the paper measure at the known exit times.

Model
-----
The demodulated analytic signal of the component in a *wide* band (half-width ``B_w``,
several times the shape's band: the steps are smeared over ``~1 / B_w`` only) at baseband
rate, ``w(t)``, is modelled as ``G[phi(x(t)) Q(t)] + sum_k e_k G[delta(t - t_k)]``.

- ``G`` is the band-pass seen at baseband: its exact power gain ``|H(f_c + nu)|^2`` times
  the sprung mass's transfer ``f^2 / (f^2 - f_v^2)`` relative to the carrier (the steps'
  spectrum spreads over the wide band, across which the transfer varies by ~2x for mode 1),
  applied by FFT.
- ``phi`` is a cubic B-spline in chainage whose knots are ``v / B`` apart (``B`` the
  shape's own band: the shape is smoother than the wide band resolves, so a step cannot be
  mistaken for a change of shape), zero at supported ends.
- ``Q(t) = exp(i p(t)) sum_k q_k H(t - t_k)``. ``H`` is the step band-limited to the
  baseband Nyquist. ``p`` is a cubic spline in time with knots a third of the crossing
  apart (demodulation by a straight line through the carrier phase, see
  ``pipeline.STEP_DEMOD``). The ``q_k`` are complex.
- ``delta`` is the band-limited impulse. The kink amplitudes ``e_k`` (at the steps and at
  the test vehicle's own entry and exit) are projected out.

Fit (:func:`fit_steps`)
-----------------------
For given step times the fit is bilinear. The complex step amplitudes ``q`` are linear for
a given shape and drift: they are eliminated (variable projection, solved exactly at every
trial), and Levenberg-Marquardt (Nielsen's damping update) runs on the shape and the drift
only, with the Kaufman Jacobian (:meth:`_Mode.refine`). Alternating least squares alone
creeps along the valley where the shape and the step amplitudes trade off, and stops far
from the minimum (seed 1, true exit times: 0.56 against 0.995 for mode 1); so does a joint
Levenberg-Marquardt on all parameters, more slowly (most fits from a sign start ran into
the 30-iteration cap; eliminated, most converge in ~5). Fits of a set of steps start from
every sign pattern of the segments between the steps (:meth:`_Mode.best_fit`): a step that
nearly cancels the vibration turns the measured phase by ~pi, which a start from the
tracked phase takes for a node. Every start is refined for three iterations, and the two
lowest residuals to convergence.

The steps are found jointly over the modes (one vehicle changes all modes at once):

- A forward path adds, up to ``max_steps``, the candidate time that most reduces the
  residuals (linear score). It searches that time with the others held (parabolas,
  span halved per round, two rounds) and refits (from two sign patterns and the warm
  start). Each trial of a search is a warm-started fit of every mode to a relative
  tolerance of 1e-5; a set of times met again is not refitted.
- Backward elimination from the longest set drops, one at a time, the step whose removal
  costs least, and re-places its neighbours.
- Of all the sets visited, the one with the best Bayesian information criterion is kept:
  ``sum_m n_m log((RSS_0m + F_m) / (RSS_m + F_m)) - K (4 M + 1) log(sum n_m)``. Here
  ``n_m = 4 B_w T`` is the number of independent real samples, ``M`` the number of modes
  and ``K`` the number of steps (one shared time, a complex step and a complex kink per
  mode). ``F_m = 1e-3`` of the mode's energy is a model floor, so that a misfit at the
  1e-4 level does not pay for a spurious step on noise-free records.
- The kept times are searched again (two sweeps, three rounds: the times' precision) and
  the shapes fitted from all sign starts (up to 16).

Two steps close together can be worth more than either alone: an exit that cancels the
free vibration another exit left.

Status and measured numbers
---------------------------
The fit is on by default (``EstimatorConfig.amplitude_steps``). It runs only when some
mode's phase turns against the carrier model (``pipeline.STEP_PHASE_SPREAD_RAD``), so a
passage with one vehicle on the deck is untouched: the nine Table-1 values stay
>= 0.9999. Measured with ``tests/test_accuracy_paper.py`` and ``tests/test_events.py``:

- ``paper_traffic`` seeds 0-5: the exits are found within ~0.09 s. The paper measure
  (18 values) has median 0.99997 and worst 0.99978 (seed 1 mode 3: three exits within
  1.3 s; 0.9993 with the joint Levenberg-Marquardt and finer forward searches). All 18 are
  >= 0.999, the issue's target. Seeds 6-15: 27 of 30 >= 0.999, the three others are
  seed 13, whose mode 1 is missed by the peak picking (the step fit does not enter).
  Before this fit: median 0.981, worst 0.62, 1 of 18 (envelope with the tracked phase);
  median 0.9985, 8 of 18 (the first step fit).
- Closed-form records with steps in all three modes: one step (equal and unequal
  amplitudes), two steps, and a near-cancelling step (|Q| to a tenth). Every shape is
  >= 0.9999 and every step time within 0.01 s, with no spurious step.
- Cost (CPU per ``paper_traffic`` passage, whole ``estimate``, seeds 0-15 on this 2-core
  machine): 0.16-0.46 s, median ~0.29 s (seed 0: ~0.29 s; the numpy path of the same
  iteration ~0.40 s, the step fit before the elimination of the step amplitudes ~2 s).
  The refinement (:meth:`_Mode.refine`, ~300 per passage) runs in a numba kernel
  (:func:`_refine_kernel`, radix-2 FFT for ``G``; ``pipeline`` pads to a power of two):
  the profile says the cost is now arithmetic, not Python overhead. Seed 0 applies ``G``
  to ~16,000 columns of 512 samples (~2.5 us per transform: ~80 ms of FFT alone); the
  rest is small dense algebra in the kernel (~90 ms), the kink projectors and the
  search's Python (~60 ms) and the envelope (~35 ms). Still ~6x the 50 ms goal of issue
  4: reaching it needs fewer trials (the searches' parabolas and the sign starts), not
  faster ones. The first call in a process compiles the kernel (~9 s on this machine,
  once: the compiled code is cached on disk, ``NUMBA_CACHE_DIR``; loading it costs
  ~50 ms). The phase-spread gate keeps all of it off the paper passage, so the budget
  there is untouched (``tests/bench/bench_estimator.py`` prints both, their ratio, the
  first call, the numpy path and the time of the code
  before). Tried and not kept: a Gauss-Newton step over all the step times at once in
  place of the parabola searches (fewer fits, but seeds 1, 2 and 8 fell below 0.999: the
  criterion is not quadratic over the search span); a lower baseband rate (5-6 samples
  per Hz: barely faster, and seed 8 lost its steps); two screening
  iterations per sign start (fails the near-cancelling closed-form case).

Known limits:

- A step time that the data hardly constrains (an exit close to two others) is found to
  ~0.1 s. The criterion is flat there, and mode 3 of seed 1 loses 2e-4 of the paper
  measure to it.
- Steps closer than ``0.5 / B_w`` (the widest band) are not separated.
- The free vibration is assumed undamped between steps: with damping each segment also
  decays, which the model does not hold (single passages of a damped bridge are not
  trusted anyway, see :mod:`.trust`).
- Noise enters only through the model floor; the fit has not been tuned on noisy records
  (the default-sensor ``bags/paper_traffic``: mode 1 0.9903 -> 0.9988, modes 2-3 not
  identified with or without it).
"""
from typing import NamedTuple

import numpy as np
from scipy import fft as sp_fft, interpolate, special

from driveby_common.compiled import jit as _jit, numba

from .envelope import tracked_phase

__all__ = ['StepFit', 'baseband_gain', 'fit_steps', 'spline_basis', 'vehicle_transfer',
           'warm_up']

#: run :meth:`_Mode.refine` in the numba kernel where the FFT length is a power of two (the
#: numpy path is the same iteration, ~2x slower; kept for other lengths and for comparison)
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


class _Mode:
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
        self._steps, self._impulses = {}, {}
        nfft = self.gain.size
        # the compiled refinement needs a radix-2 FFT length
        self.compiled = (COMPILED and numba is not None and nfft >= 2
                         and nfft & (nfft - 1) == 0)
        if self.compiled:
            self._plan = _fft_plan(nfft)
            self.bm_c = np.ascontiguousarray(self.bm, dtype=np.float64)
            self.pd_c = np.ascontiguousarray(self.pd, dtype=np.float64)
            self._gain_rev = np.ascontiguousarray(self.gain[self._plan[0]] / nfft,
                                                  dtype=np.float64)
            self._r0 = int(np.argmax(self.rows)) if np.any(self.rows) else 0
            self._r1 = self._r0 + int(np.sum(self.rows))
        self.wr = self.w[self.rows]
        self.use([])

    def step(self, t_s):
        """
        Return the unit step at ``t_s`` on the baseband grid, band-limited to its Nyquist.

        ``1/2 + Si(pi fs_b (t - t_s)) / pi``: the continuous step seen through an ideal
        low-pass at the baseband Nyquist, which is what the band-pass ``G`` sees of it; a
        sampled sharp step would fold its ``1 / nu`` spectrum back into the band.
        """
        got = self._steps.get(t_s)
        if got is None:
            got = 0.5 + special.sici(np.pi * self.fs_b * (self.t - t_s))[0] / np.pi
            if len(self._steps) < 4096:
                self._steps[t_s] = got
        return got

    def G(self, cols):
        """Apply the band-pass at baseband (FFT with the exact gain, zero padded: no wrap)."""
        f = sp_fft.fft(cols, self.gain.size, axis=0)
        f *= self._gain_col
        return sp_fft.ifft(f, axis=0, overwrite_x=True)[:self.n]

    def impulse(self, t_s):
        """Band-limited unit impulse at ``t_s`` (the derivative of :meth:`step`, per sample)."""
        got = self._impulses.get(t_s)
        if got is None:
            got = np.sinc(self.fs_b * (self.t - t_s))
            if len(self._impulses) < 4096:
                self._impulses[t_s] = got
        return got

    def use(self, events):
        """Set the kink columns for the step times ``events`` (projector and data)."""
        key = tuple(float(e) for e in events)
        if key == self._events:
            return
        self._events = key
        times = list(self.fixed_kinks) + (list(key) if self.kinks else [])
        if not times:
            self.u = self.uh = None
            self.wr = self.w[self.rows]
            return
        imp = np.stack([self.impulse(t) for t in times], axis=1)
        if self.compiled:
            none = np.zeros((self._r1 - self._r0, 0), dtype=complex)
            eg = _g_rows(imp.astype(complex), self._gain_rev, self._plan[1], self._plan[2],
                         self._r0, self._r1, none, none)
        else:
            eg = self.G(imp)[self.rows]
        u, sv, _ = np.linalg.svd(eg, full_matrices=False)
        self.u = u[:, sv > 1e-9 * sv[0]] if sv.size and sv[0] > 0 else None
        self.u = self.u if self.u is None or self.u.shape[1] else None
        self.uh = None if self.u is None else np.ascontiguousarray(self.u.conj().T)
        self.wr = self.proj(self.w[self.rows])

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

        ``compiled`` (default: when the FFT length allows, :data:`COMPILED`) runs the same
        iteration in the numba kernel :func:`_refine_kernel`; False: the numpy path.
        """
        self.use(events)
        n = self.n
        ones = np.ones(n)
        h = np.stack([ones] + [self.step(float(te)) for te in events], axis=1)
        c = np.array(fit.coef, dtype=np.float64)
        a = np.array(fit.drift, dtype=np.float64)
        if self.compiled and (compiled is None or compiled):
            if self.u is None:
                u = uh = np.zeros((int(self._r1 - self._r0), 0), dtype=complex)
            else:
                u, uh = np.ascontiguousarray(self.u), self.uh
            c, a, q, rss, r = _refine_kernel(
                c, a, np.ascontiguousarray(self.wr, dtype=complex), h, self.bm_c, self.pd_c,
                self._gain_rev, self._plan[1], self._plan[2], self._r0, self._r1, u, uh,
                int(iters), float(tol))
            full = np.zeros(n, dtype=complex)
            full[self.rows] = r
            s = float(np.max(np.abs(c))) or 1.0
            return StepFit(c / s, a, q * s, float(rss), full)
        nc, na = c.size, a.size
        wr = self.wr

        def state(c, a):
            # returns (rss, residual, q, (aq, P), phi, ph): ``aq P`` projects on the span of
            # the step columns aq (P = gram^-1 aq^H, or qq^H with aq = qq R when the Gram
            # matrix is not positive definite)
            ph = np.exp(1j * (self.pd @ a)) if na else ones
            phi = self.bm @ c
            aq = self.gr((phi * ph)[:, None] * h)
            aqh = aq.conj().T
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

        rss, r, q, qq, phi, ph = state(c, a)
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
            diag = np.diag_indices_from(jtj)
            improved = False
            for _ in range(8):
                try:
                    damped = jtj.copy()
                    damped[diag] += lam * d
                    delta = np.linalg.solve(damped, jtr)
                except np.linalg.LinAlgError:
                    lam *= nu_lam
                    nu_lam *= 2.0
                    continue
                c1, a1 = c + delta[:nc], a + delta[nc:]
                got = state(c1, a1)
                if got[0] < rss:
                    # gain ratio against the linear model's prediction (Nielsen's update)
                    pred = float(delta @ (jtr + lam * d * delta))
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
        full = np.zeros(n, dtype=complex)
        full[self.rows] = r
        # scale: shape peak 1 (the shape / amplitude split is free)
        s = float(np.max(np.abs(c))) or 1.0
        return StepFit(c / s, a, q * s, rss, full)

    def starts(self, events, max_combos=16):
        """
        Return starting points that differ in the sign of the shape in each segment.

        A step whose new amplitude nearly cancels the old one turns the measured phase by
        about pi, which a start from the tracked phase takes for a node of the shape; the
        sign of each segment after a step is therefore tried both ways.
        """
        self.use(events)
        n = self.n
        base = np.real(self.w * np.exp(-1j * tracked_phase(
            self.w, np.zeros(n), self.fs_b, self.half_width, self.i0, self.i1)))
        seg = np.searchsorted(np.asarray(sorted(events)), self.t, side='right')
        k = len(events)
        combos = [np.array([1.0] + [1.0 - 2.0 * ((j >> b) & 1) for b in range(k)])
                  for j in range(min(2 ** k, max_combos))]
        out = []
        bmr = self.bm[self.rows]
        for sig in combos:
            c = np.linalg.lstsq(bmr, (base * sig[seg])[self.rows], rcond=None)[0]
            out.append(StepFit(c, self.a0.copy(), None, 0.0, None))
        return out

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


def fit_steps(modes, *, candidates_s, min_separation_s, max_steps=5,
              model_floor=1e-3, sweeps=2, sign_starts=2, rounds=2, final_rounds=3):
    """
    Joint step selection over the modes (see the module notes).

    Parameters
    ----------
    modes : list of dict
        Keyword arguments of :class:`_Mode` per mode.
    candidates_s : ndarray
        Candidate step times (s, on the modes' common clock).
    min_separation_s : float
        Smallest spacing of two steps.
    max_steps : int
        Length of the forward path.
    model_floor : float
        Residual floor of the model, fraction of each mode's energy in the window, added to
        every residual in the criterion: without noise (or where the model is good to
        ~1e-4 only) any misfit, however small, would pay for another step.
    sweeps : int
        Sweeps over the kept steps, each step's time searched with the others held.
    sign_starts : int
        Sign patterns tried when a set of steps on the path is fitted (:meth:`_Mode.starts`).
    rounds : int
        Rounds of each one-dimensional time search on the forward path (parabola, span
        halved per round, starting at half the separation); one less when a neighbour of a
        dropped step is re-placed.
    final_rounds : int
        Rounds of the searches of the final sweeps (the step times' precision: the span
        ends at half the separation over ``2 ** final_rounds``, then the parabola).

    Returns
    -------
    (tuple of step times, list of (_Mode, StepFit))

    """
    ms = [_Mode(**m) for m in modes]
    fits0 = [m.refine([], m.starts([])[0]) for m in ms]
    n_tot = sum(m.n_real for m in ms)
    per_mode = 4 if all(m.kinks for m in ms) else 2
    penalty = (per_mode * len(ms) + 1) * np.log(max(n_tot, 2.0))
    cand = np.asarray(candidates_s, dtype=np.float64)
    span0 = 0.5 * min_separation_s
    floors = [model_floor * float(np.sum(np.abs(m.w[m.rows]) ** 2)) for m in ms]

    def criterion(tr):
        return sum(m.n_real * np.log((f.rss + fl) / max(g.rss + fl, 1e-300))
                   for m, f, g, fl in zip(ms, fits0, tr, floors) if f.rss > 0)

    seen = {}

    def joint(evs, fits):
        # a set of times met again (a later sweep, a neighbour re-placed where it was) is
        # not refitted: the warm starts differ only inside the fit's tolerance
        key = tuple(round(float(e), 6) for e in sorted(evs))
        if key not in seen:
            tr = [m.refine(evs, f, iters=10, tol=1e-5) for m, f in zip(ms, fits)]
            seen[key] = (criterion(tr), tr)
        return seen[key]

    def thorough(evs, fits):
        # warm starts creep: each set on the path is fitted from the sign starts too
        tr = [m.best_fit(evs, [f], max_combos=sign_starts, tol=1e-6)
              for m, f in zip(ms, fits)]
        return criterion(tr), tr

    def search(others, t0, fits, rounds, span=span0):
        # the time of one step, the others held: parabola through trials, narrowed
        tried = {}

        lo = max([e + min_separation_s for e in others if e < t0] + [cand[0]])
        hi = min([e - min_separation_s for e in others if e > t0] + [cand[-1]])

        def at(t):
            t = float(np.clip(t, lo, hi))
            if t not in tried:
                tried[t] = joint(sorted(others + [t]), fits)
            return tried[t][0]

        tk = float(np.clip(t0, lo, hi))
        for _ in range(rounds):
            gm, g0, gp = at(tk - span), at(tk), at(tk + span)
            if gm > g0 and gm >= gp:
                tk = float(np.clip(tk - span, lo, hi))
            elif gp > g0:
                tk = float(np.clip(tk + span, lo, hi))
            else:
                den = gm - 2.0 * g0 + gp
                if den < 0:
                    off = float(np.clip(0.5 * (gm - gp) / den, -1.0, 1.0)) * span
                    if at(tk + off) > g0:
                        tk = float(np.clip(tk + off, lo, hi))
                span *= 0.5
        g, tr = tried[float(tk)]
        return float(tk), g, tr

    events, fits = [], fits0
    path = [(0.0, [], fits0)]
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
                fl = floors[ms.index(m)]
                gain += m.n_real * np.log((f.rss + fl) / (left + fl))
        best = float(c[int(np.argmax(gain))])
        tk, g0, trial = search(events, best, fits, rounds)
        g0, trial = max([(g0, trial), thorough(sorted(events + [tk]), trial)],
                        key=lambda gt: gt[0])
        events = sorted(events + [tk])
        fits = trial
        path.append((g0, list(events), fits))
        net = [g - len(evs) * penalty for g, evs, _ in path]
        if len(net) >= 3 and net[-1] < net[-2] < net[-3]:
            break           # two additions in a row that do not pay for themselves
    # backward elimination from the longest set: a step taken early for a wrong reason
    # (before its neighbours were in the model) is dropped again
    events, fits = list(path[-1][1]), path[-1][2]
    while len(events) > 1:
        trials = []
        for j in range(len(events)):
            evs = events[:j] + events[j + 1:]
            trials.append((*joint(evs, fits), evs))
        g, fits, kept = max(trials, key=lambda tr: tr[0])
        gone = (set(events) - set(kept)).pop()
        events = kept
        # the neighbours of the removed step take over its change: re-place them
        for nb in [e for e in events if abs(e - gone) <= 3.0 * min_separation_s]:
            others = [e for e in events if e != nb]
            tk, g, fits = search(others, nb, fits, max(1, rounds - 1))
            events = sorted(others + [tk])
        g, fits = max([(g, fits), thorough(events, fits)], key=lambda gt: gt[0])
        path.append((g, list(events), fits))
    net = [g - len(evs) * penalty for g, evs, _ in path]
    k = int(np.argmax(net))
    if k == 0 or not net[k] > 0:
        return (), list(zip(ms, fits0))
    events, fits = list(path[k][1]), path[k][2]
    for _ in range(sweeps):
        for j in range(len(events)):
            others = events[:j] + events[j + 1:]
            tk, _, fits = search(others, events[j], fits, final_rounds)
            events = sorted(others + [tk])
    fits = [m.best_fit(events, [f])
            for m, f in zip(ms, fits)]
    return tuple(events), list(zip(ms, fits))


# ---------------------------------------------------------------------------------------
# Compiled inner refinement (numba): the same Levenberg-Marquardt as :meth:`_Mode.refine`
# with ``G`` as a radix-2 FFT, so that a trial costs no Python call per array operation.
# Used when the FFT length is a power of two (``pipeline`` pads to one); else the numpy
# path runs.


def _fft_plan(nfft):
    """
    Bit-reversal permutation and twiddles of a radix-2 FFT of length ``nfft``.

    The twiddles of the stage of half-length ``h`` are ``exp(-2 pi i k / (2 h))`` at
    ``h + k`` (real and imaginary parts).
    """
    bits = int(nfft).bit_length() - 1
    idx = np.arange(nfft)
    rev = np.zeros(nfft, dtype=np.int64)
    for b in range(bits):
        rev |= ((idx >> b) & 1) << (bits - 1 - b)
    tw = np.ones(max(2, nfft), dtype=complex)
    h = 1
    while h < nfft:
        tw[h:2 * h] = np.exp(-1j * np.pi * np.arange(h) / h)
        h *= 2
    return rev, np.ascontiguousarray(tw.real), np.ascontiguousarray(tw.imag)


@_jit
def _g_rows(cols, gain_rev, tw_re, tw_im, r0, r1, u, uh):
    """
    ``G`` of the columns on rows ``r0:r1``, the span of ``u`` projected out.

    Radix-2 FFT of all columns at once (the innermost loop runs over the columns):
    decimation in frequency forward (output in bit-reversed order), the gain applied in
    that order (``gain_rev``, divided by the length), decimation in time back: no
    permutation.
    """
    n, m = cols.shape
    nfft = gain_rev.size
    xr = np.zeros((nfft, m))
    xi = np.zeros((nfft, m))
    for i in range(n):
        for c in range(m):
            xr[i, c] = cols[i, c].real
            xi[i, c] = cols[i, c].imag
    h = nfft // 2
    while h >= 1:
        for start in range(0, nfft, 2 * h):
            for k in range(h):
                i = start + k
                j = i + h
                wr, wi = tw_re[h + k], tw_im[h + k]
                for c in range(m):
                    ar, ai, br, bi = xr[i, c], xi[i, c], xr[j, c], xi[j, c]
                    xr[i, c] = ar + br
                    xi[i, c] = ai + bi
                    dr, di = ar - br, ai - bi
                    xr[j, c] = dr * wr - di * wi
                    xi[j, c] = dr * wi + di * wr
        h //= 2
    for i in range(nfft):
        g = gain_rev[i]
        for c in range(m):
            xr[i, c] *= g
            xi[i, c] *= g
    h = 1
    while h < nfft:
        for start in range(0, nfft, 2 * h):
            for k in range(h):
                i = start + k
                j = i + h
                wr, wi = tw_re[h + k], tw_im[h + k]
                for c in range(m):
                    br = xr[j, c] * wr + xi[j, c] * wi
                    bi = xi[j, c] * wr - xr[j, c] * wi
                    ar, ai = xr[i, c], xi[i, c]
                    xr[i, c] = ar + br
                    xi[i, c] = ai + bi
                    xr[j, c] = ar - br
                    xi[j, c] = ai - bi
        h *= 2
    out = np.empty((r1 - r0, m), dtype=np.complex128)
    for i in range(r0, r1):
        for c in range(m):
            out[i - r0, c] = xr[i, c] + 1j * xi[i, c]
    if u.shape[1] > 0:
        out = out - u @ (uh @ out)
    return out


@_jit
def _chol_solve(g, b):
    """Solve ``g x = b`` for Hermitian ``g`` by Cholesky; (x, False) when not pos. def."""
    m = g.shape[0]
    low = np.zeros((m, m), dtype=np.complex128)
    for j in range(m):
        s = g[j, j].real
        for k in range(j):
            s -= abs(low[j, k]) ** 2
        if not s > 0.0:
            return b, False
        low[j, j] = np.sqrt(s)
        for i in range(j + 1, m):
            z = g[i, j]
            for k in range(j):
                z -= low[i, k] * low[j, k].conjugate()
            low[i, j] = z / low[j, j]
    x = b.copy()
    nc = b.shape[1]
    for c in range(nc):
        for i in range(m):
            z = x[i, c]
            for k in range(i):
                z -= low[i, k] * x[k, c]
            x[i, c] = z / low[i, i]
        for i in range(m - 1, -1, -1):
            z = x[i, c]
            for k in range(i + 1, m):
                z -= low[k, i].conjugate() * x[k, c]
            x[i, c] = z / low[i, i].real
    return x, True


@_jit
def _state(c, a, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh):
    """
    Residual for shape ``c`` and drift ``a``, the step amplitudes solved exactly.

    Returns (rss, residual, q, base, pm, phi, ph): ``base @ pm`` projects on the span of
    the step columns (``pm = gram^-1 aq^H`` with ``base = aq``, or ``qq, qq^H`` when the
    Gram matrix is not positive definite).
    """
    n, nh = h.shape
    nc, na = c.size, a.size
    ph = np.empty(n, dtype=np.complex128)
    phi = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(na):
            s += pd[i, k] * a[k]
        ph[i] = np.exp(1j * s)
        s = 0.0
        for k in range(nc):
            s += bm[i, k] * c[k]
        phi[i] = s
    cols = np.empty((n, nh), dtype=np.complex128)
    for i in range(n):
        v = phi[i] * ph[i]
        for k in range(nh):
            cols[i, k] = v * h[i, k]
    aq = _g_rows(cols, gain, tw_re, tw_im, r0, r1, u, uh)
    aqh = np.ascontiguousarray(aq.conj().T)
    pm, ok = _chol_solve(aqh @ aq, aqh)
    if ok:
        q = pm @ wr
        r = wr - aq @ q
        base = aq
    else:
        qq, rq = np.linalg.qr(aq)
        base = np.ascontiguousarray(qq)
        pm = np.ascontiguousarray(qq.conj().T)
        coef = pm @ wr
        eps = np.finfo(np.float64).eps * max(rq.shape[0], rq.shape[1])
        q = np.linalg.lstsq(rq, coef, rcond=eps)[0]
        r = wr - base @ coef
    rss = 0.0
    for i in range(r.size):
        rss += r[i].real ** 2 + r[i].imag ** 2
    return rss, r, q, base, pm, phi, ph


@_jit
def _refine_kernel(c, a, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh, iters, tol):
    """Levenberg-Marquardt of :meth:`_Mode.refine`; returns (c, a, q, rss, residual)."""
    n, nh = h.shape
    nc, na = c.size, a.size
    npar = nc + na
    rss, r, q, base, pm, phi, ph = _state(c, a, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh)
    lam, nu_lam = 1e-3, 2.0
    cols = np.empty((n, npar), dtype=np.complex128)
    for _ in range(iters):
        for i in range(n):
            bq = 0.0j
            for k in range(nh):
                bq += h[i, k] * q[k]
            bq *= ph[i]
            for j in range(nc):
                cols[i, j] = bm[i, j] * bq
            v = 1j * phi[i] * bq
            for j in range(na):
                cols[i, nc + j] = v * pd[i, j]
        jac = _g_rows(cols, gain, tw_re, tw_im, r0, r1, u, uh)
        jac = jac - base @ (pm @ jac)
        # real parameters: Re(J^H J) = Jr^T Jr + Ji^T Ji, Re(J^H r) likewise
        m_r = jac.shape[0]
        js = np.empty((2 * m_r, npar))
        rs = np.empty(2 * m_r)
        for i in range(m_r):
            for k in range(npar):
                js[i, k] = jac[i, k].real
                js[m_r + i, k] = jac[i, k].imag
            rs[i] = r[i].real
            rs[m_r + i] = r[i].imag
        jst = np.ascontiguousarray(js.T)
        jtj = jst @ js
        jtr = jst @ rs
        d = np.empty(npar)
        for k in range(npar):
            d[k] = jtj[k, k] if jtj[k, k] > 0 else 1.0
        improved = False
        for _t in range(8):
            damped = jtj.copy()
            for k in range(npar):
                damped[k, k] += lam * d[k]
            # the damped normal matrix is symmetric positive definite: Cholesky
            sol, ok = _chol_solve(damped.astype(np.complex128),
                                  jtr.astype(np.complex128).reshape((npar, 1)))
            delta = sol[:, 0].real.copy()
            if not ok:
                lam *= nu_lam
                nu_lam *= 2.0
                continue
            c1 = c + delta[:nc]
            a1 = a + delta[nc:]
            got = _state(c1, a1, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh)
            if got[0] < rss:
                pred = 0.0
                for k in range(npar):
                    pred += delta[k] * (jtr[k] + lam * d[k] * delta[k])
                rho = (rss - got[0]) / pred if pred > 0 else 1.0
                improved = rss - got[0] > tol * rss
                c, a = c1, a1
                rss, r, q, base, pm, phi, ph = got
                lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-9)
                nu_lam = 2.0
                break
            lam *= nu_lam
            nu_lam *= 2.0
        if not improved:
            break
    return c, a, q, rss, r


def warm_up():
    """
    Compile (or load from the numba cache) the refinement kernel on a tiny synthetic mode.

    A long-running process (the estimator node) calls this once at start-up, so the first
    traffic passage is not delayed by the compilation (~9 s on an empty cache, ~50 ms from
    it) and the kernel's memory is there from the start. Returns True when the kernel ran.
    """
    fs_b, n, nfft, v, length = 20.0, 64, 64, 3.0, 10.0
    t = np.arange(n) / fs_b
    nu = np.fft.fftfreq(nfft, 1.0 / fs_b)
    mode = _Mode(w=np.exp(1j * t) * np.sin(np.pi * np.clip(v * t / length, 0.0, 1.0)),
                 x_m=v * t, t_s=t, i0=0, i1=n, gain=1.0 / (1.0 + (nu / 1.5) ** 8),
                 length_m=length, knot_spacing_m=v / 0.5, window=(0, n), supported_ends=True,
                 drift_terms=0, fs_b_hz=fs_b, half_width_hz=1.5,
                 transients_s=(0.0, length / v), drift_knot_s=length / v / 3)
    if not mode.compiled:
        return False
    mode.refine([1.5], mode.starts([1.5])[0], compiled=True)
    return True
