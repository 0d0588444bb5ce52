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
  machine): 0.25-0.7 s, median ~0.44 s, about 1,100-3,600 band-pass applications (FFT)
  of a few hundred samples; before the elimination of the step amplitudes and the cheaper
  search: 1.0-3.0 s, median ~1.8 s, ~14,000 applications on seed 0 (``make bench``:
  seed 0 ~0.44-0.49 s against ~1.94 s, 4-4.5x). Nearly all of it is Python overhead per call (the
  arrays are small): the trials of the time searches (~2/3, each a fit of all modes) and
  the sign starts (~1/3). Still ~10x the 50 ms goal of issue 4; the phase-spread gate
  keeps it off the paper passage, so the budget there is untouched
  (``tests/bench/bench_estimator.py`` prints both, their ratio and the time of the code
  before). Tried and not kept: a Gauss-Newton step over all the step times at once in
  place of the parabola searches (fewer fits, but seeds 1, 2 and 8 fell below 0.999: the
  criterion is not quadratic over the search span); a lower baseband rate (5-6 samples
  per Hz: barely faster, the calls dominate, and seed 8 lost its steps); two screening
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
from scipy import interpolate, special

from .envelope import tracked_phase

__all__ = ['StepFit', 'baseband_gain', 'fit_steps', 'spline_basis', 'vehicle_transfer']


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
        self.u = None
        self.wr = self.w[self.rows]
        self.use([])

    def step(self, t_s):
        """
        Return the unit step at ``t_s`` on the baseband grid, band-limited to its Nyquist.

        ``1/2 + Si(pi fs_b (t - t_s)) / pi``: the continuous step seen through an ideal
        low-pass at the baseband Nyquist, which is what the band-pass ``G`` sees of it; a
        sampled sharp step would fold its ``1 / nu`` spectrum back into the band.
        """
        return 0.5 + special.sici(np.pi * self.fs_b * (self.t - t_s))[0] / np.pi

    def G(self, cols):
        """Apply the band-pass at baseband (FFT with the exact gain, zero padded: no wrap)."""
        f = np.fft.fft(cols, self.gain.size, axis=0) * self.gain[:, None]
        return np.fft.ifft(f, axis=0)[:self.n]

    def impulse(self, t_s):
        """Band-limited unit impulse at ``t_s`` (the derivative of :meth:`step`, per sample)."""
        return np.sinc(self.fs_b * (self.t - t_s))

    def use(self, events):
        """Set the kink columns for the step times ``events`` (projector and data)."""
        key = tuple(float(e) for e in events)
        if key == self._events:
            return
        self._events = key
        times = list(self.fixed_kinks) + (list(key) if self.kinks else [])
        if not times:
            self.u = None
            self.wr = self.w[self.rows]
            return
        eg = self.G(np.stack([self.impulse(t) for t in times], axis=1))[self.rows]
        u, sv, _ = np.linalg.svd(eg, full_matrices=False)
        self.u = u[:, sv > 1e-9 * sv[0]] if sv.size and sv[0] > 0 else None
        self.u = self.u if self.u is None or self.u.shape[1] else None
        self.wr = self.proj(self.w[self.rows])

    def proj(self, x_rows):
        """Remove the span of the transient columns (rows of the fitted window)."""
        if self.u is None:
            return x_rows
        return x_rows - self.u @ (self.u.conj().T @ x_rows)

    def gr(self, cols):
        """``G`` of the columns on the fitted window, kinks projected out."""
        return self.proj(self.G(cols)[self.rows])

    def refine(self, events, fit, iters=30, tol=1e-9):
        """
        Levenberg-Marquardt on the shape and the drift, the steps eliminated (from ``fit``).

        For a given shape and drift the complex step amplitudes are linear: they are solved
        exactly at every trial (variable projection, Kaufman's Jacobian: the shape and drift
        columns projected off the span of the step columns). Joint steps on all parameters
        creep along the valley where the shape and the step amplitudes trade against each
        other; with the amplitudes eliminated the valley is gone (the shape's scale, now a
        null direction, is held by the damping and normalised at the end).
        """
        self.use(events)
        n = self.n
        h = np.stack([np.ones(n)] + [self.step(te) for te in events], axis=1)
        c = fit.coef.copy()
        a = fit.drift.copy()
        nc, na = c.size, a.size
        wr = self.wr

        def state(c, a):
            ph = np.exp(1j * (self.pd @ a)) if na else np.ones(n)
            phi = self.bm @ c
            aq = self.gr((phi * ph)[:, None] * h)
            aqh = aq.conj().T
            try:
                # Cholesky of the few step columns' Gram matrix: aq = qq R, R = chol^H
                chol = np.linalg.cholesky(aqh @ aq)
                qq = np.linalg.solve(chol, aqh).conj().T
                coef = qq.conj().T @ wr
                q = np.linalg.solve(chol.conj().T, coef)
            except np.linalg.LinAlgError:
                qq, rq = np.linalg.qr(aq)
                coef = qq.conj().T @ wr
                q = np.linalg.lstsq(rq, coef, rcond=None)[0]
            r = wr - qq @ coef
            return float(np.real(np.vdot(r, r))), r, q, qq, phi, ph

        rss, r, q, qq, phi, ph = state(c, a)
        lam, nu_lam = 1e-3, 2.0
        for _ in range(iters):
            big_q = (h @ q) * ph
            jac = self.gr(np.concatenate([self.bm * big_q[:, None],
                                          1j * (phi * big_q)[:, None] * self.pd], axis=1))
            jac = jac - qq @ (qq.conj().T @ jac)
            jh = jac.conj().T               # real parameters: Re(J^H J), Re(J^H r)
            jtj = (jh @ jac).real
            jtr = (jh @ r).real
            d = np.diag(jtj).copy()
            d[d <= 0] = 1.0
            improved = False
            for _ in range(8):
                try:
                    delta = np.linalg.solve(jtj + lam * np.diag(d), jtr)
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
