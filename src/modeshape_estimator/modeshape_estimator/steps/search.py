"""
The search over step times of the step fit, jointly over the modes.

One vehicle entering or leaving the deck changes all modes at once, so the step times are
shared: a forward path adds the step that most reduces the residuals, backward elimination
drops steps taken for a wrong reason, the Bayesian information criterion picks the set,
and the kept times are searched again (the method is described in
:mod:`modeshape_estimator.events`). Each trial fits every mode for given times
(:meth:`.model.StepMode.refine`).
"""
import numpy as np

from .model import StepMode

__all__ = ['fit_steps']


class _Search:
    """State of one joint search: the modes, their step-free fits and the criterion."""

    #: Levenberg-Marquardt iterations of each trial of the forward and backward time
    #: searches: 0 holds each mode's shape and drift at the warm start and solves the step
    #: amplitudes only (one pass of the step columns through ``G`` instead of ~3
    #: iterations of the Jacobian); each set kept on the path is refitted in full
    #: (:meth:`thorough`). Measured on ``paper_traffic`` seeds 0-5: a quarter less work,
    #: worst paper measure 0.99980 against 0.99983 with refined trials.
    trial_iters = 0
    #: relative tolerance of a refined trial
    trial_tol = 1e-5
    #: iterations of the trials of the final sweeps, which set the times' precision
    polish_iters = 10
    #: screening iterations of each start when a set on the path is fitted
    #: (:meth:`thorough`), and the starts then refined to convergence (the lowest); the
    #: final fit (:meth:`polish`) screens for three and refines two, which the
    #: near-cancelling closed-form record needs. Measured on ``paper_traffic`` seeds 0-15:
    #: a third less work, every paper measure the same to 1e-6.
    thorough_screen = 1
    thorough_keep = 1

    def __init__(self, modes, candidates_s, min_separation_s, model_floor, sign_starts):
        self.ms = [StepMode(**m) for m in modes]
        self.fits0 = [m.refine([], m.starts([])[0]) for m in self.ms]
        n_tot = sum(m.n_real for m in self.ms)
        per_mode = 4 if all(m.kinks for m in self.ms) else 2
        self.penalty = (per_mode * len(self.ms) + 1) * np.log(max(n_tot, 2.0))
        self.cand = np.asarray(candidates_s, dtype=np.float64)
        self.sep = float(min_separation_s)
        self.floors = [model_floor * float(np.sum(np.abs(m.w[m.rows]) ** 2)) for m in self.ms]
        self.sign_starts = sign_starts
        self.seen = {}

    def criterion(self, fits):
        """Log-likelihood gain of the fits over the step-free fits (floored residuals)."""
        return sum(m.n_real * np.log((f.rss + fl) / max(g.rss + fl, 1e-300))
                   for m, f, g, fl in zip(self.ms, self.fits0, fits, self.floors) if f.rss > 0)

    def joint(self, evs, fits):
        """Criterion and fits for step times ``evs``, warm-started from ``fits``."""
        # a set of times met again (a later sweep, a neighbour re-placed where it was) is
        # not refitted: the warm starts differ only inside the fit's tolerance
        key = tuple(round(float(e), 6) for e in sorted(evs))
        if key not in self.seen:
            tr = [m.refine(evs, f, iters=self.trial_iters, tol=self.trial_tol)
                  for m, f in zip(self.ms, fits)]
            self.seen[key] = (self.criterion(tr), tr)
        return self.seen[key]

    def thorough(self, evs, fits):
        """Criterion and fits for ``evs`` from the sign starts too (warm starts creep)."""
        # a set met again (backward elimination back on a set of the forward path, its
        # neighbours left where they were) keeps its fits
        key = ('thorough',) + tuple(round(float(e), 6) for e in sorted(evs))
        if key not in self.seen:
            tr = [m.best_fit(evs, [f], max_combos=self.sign_starts, tol=1e-6,
                             keep=self.thorough_keep, screen=self.thorough_screen)
                  for m, f in zip(self.ms, fits)]
            self.seen[key] = (self.criterion(tr), tr)
        return self.seen[key]

    def search(self, others, t0, fits, rounds, span=None):
        """Search the time of one step, the others held: parabola through trials, narrowed."""
        span = 0.5 * self.sep if span is None else span
        tried = {}
        lo = max([e + self.sep for e in others if e < t0] + [self.cand[0]])
        hi = min([e - self.sep for e in others if e > t0] + [self.cand[-1]])

        def at(t):
            t = float(np.clip(t, lo, hi))
            if t not in tried:
                tried[t] = self.joint(sorted(others + [t]), fits)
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

    def net(self, path):
        """Criterion less the penalty of each set on the path."""
        return [g - len(evs) * self.penalty for g, evs, _ in path]

    def best_candidate(self, events, fits):
        """Return the candidate time clear of ``events`` whose step most lowers the residuals."""
        ok = np.ones(self.cand.size, dtype=bool)
        for e in events:
            ok &= np.abs(self.cand - e) >= self.sep
        if not np.any(ok):
            return None
        c = self.cand[ok]
        gain = np.zeros(c.size)
        for m, f, fl in zip(self.ms, fits, self.floors):
            if f.rss > 0:
                left = np.maximum(f.rss - m.scores(f, c), 1e-12 * f.rss)
                gain += m.n_real * np.log((f.rss + fl) / (left + fl))
        return float(c[int(np.argmax(gain))])

    def forward(self, max_steps, rounds):
        """Forward path: add the best step, up to ``max_steps``; returns the path."""
        events, fits = [], self.fits0
        path = [(0.0, [], self.fits0)]
        for _ in range(max_steps):
            best = self.best_candidate(events, fits)
            if best is None:
                break
            tk, g0, trial = self.search(events, best, fits, rounds)
            g0, trial = max([(g0, trial), self.thorough(sorted(events + [tk]), trial)],
                            key=lambda gt: gt[0])
            events = sorted(events + [tk])
            fits = trial
            path.append((g0, list(events), fits))
            net = self.net(path)
            if len(net) >= 3 and net[-1] < net[-2] < net[-3]:
                break           # two additions in a row that do not pay for themselves
        return path

    def backward(self, path, rounds):
        """Backward elimination from the longest set on ``path`` (extended in place)."""
        # a step taken early for a wrong reason (before its neighbours were in the model)
        # is dropped again
        events, fits = list(path[-1][1]), path[-1][2]
        while len(events) > 1:
            trials = []
            for j in range(len(events)):
                evs = events[:j] + events[j + 1:]
                trials.append((*self.joint(evs, fits), evs))
            g, fits, kept = max(trials, key=lambda tr: tr[0])
            gone = (set(events) - set(kept)).pop()
            events = kept
            # the neighbours of the removed step take over its change: re-place them
            for nb in [e for e in events if abs(e - gone) <= 3.0 * self.sep]:
                others = [e for e in events if e != nb]
                tk, g, fits = self.search(others, nb, fits, max(1, rounds - 1))
                events = sorted(others + [tk])
            g, fits = max([(g, fits), self.thorough(events, fits)], key=lambda gt: gt[0])
            path.append((g, list(events), fits))
        return path

    def polish(self, events, fits, sweeps, final_rounds):
        """Search each kept time again (``sweeps`` sweeps), then fit from all sign starts."""
        if self.polish_iters != self.trial_iters:
            self.trial_iters = self.polish_iters
            self.seen = {}          # the trials so far were fitted with other iterations
        for _ in range(sweeps):
            for j in range(len(events)):
                others = events[:j] + events[j + 1:]
                tk, _, fits = self.search(others, events[j], fits, final_rounds)
                events = sorted(others + [tk])
        fits = [m.best_fit(events, [f]) for m, f in zip(self.ms, fits)]
        return tuple(events), fits


def fit_steps(modes, *, candidates_s, min_separation_s, max_steps=5,
              model_floor=1e-3, sweeps=1, sign_starts=2, rounds=1, final_rounds=2):
    """
    Joint step selection over the modes (see :mod:`modeshape_estimator.events`).

    Parameters
    ----------
    modes : list of dict
        Keyword arguments of :class:`.model.StepMode` per mode.
    candidates_s : ndarray
        Candidate step times (s, on the modes' common clock).
    min_separation_s : float
        Smallest spacing of two steps, s.
    max_steps : int
        Length of the forward path.
    model_floor : float
        Residual floor of the model, fraction of each mode's energy in the window, added to
        every residual in the criterion: without noise (or where the model is good to
        ~1e-4 only) any misfit, however small, would pay for another step.
    sweeps : int
        Sweeps over the kept steps, each step's time searched with the others held.
    sign_starts : int
        Sign patterns tried when a set of steps on the path is fitted
        (:meth:`.model.StepMode.starts`).
    rounds : int
        Rounds of each one-dimensional time search on the forward path (parabola, span
        halved per round, starting at half the separation); one less when a neighbour of a
        dropped step is re-placed.
    final_rounds : int
        Rounds of the searches of the final sweeps (the step times' precision: the span
        ends at half the separation over ``2 ** final_rounds``, then the parabola).

    Returns
    -------
    tuple
        (step times in s, ascending; list of (StepMode, StepFit) per mode). No steps: the
        empty tuple and the step-free fits.

    """
    s = _Search(modes, candidates_s, min_separation_s, model_floor, sign_starts)
    path = s.backward(s.forward(max_steps, rounds), rounds)
    net = s.net(path)
    k = int(np.argmax(net))
    if k == 0 or not net[k] > 0:
        return (), list(zip(s.ms, s.fits0))
    events, fits = s.polish(list(path[k][1]), path[k][2], sweeps, final_rounds)
    return events, list(zip(s.ms, fits))
