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
  ``step_shapes.STEP_DEMOD``). The ``q_k`` are complex.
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
tracked phase takes for a node. In the final fit every start is refined for three
iterations, and the two lowest residuals to convergence; a set on the search path (below)
screens its starts for one iteration and refines the lowest.

The steps are found jointly over the modes (one vehicle changes all modes at once):

- A forward path adds, up to ``max_steps``, the candidate time that most reduces the
  residuals (linear score). It searches that time with the others held (parabolas,
  span halved per round, one round) and refits (from two sign patterns and the warm
  start). A trial of a search holds every mode's shape and drift at the warm start and
  solves the step amplitudes only; a set of times met again (a trial, or a set of the
  forward path that backward elimination comes back to) is not refitted.
- Backward elimination from the longest set drops, one at a time, the step whose removal
  costs least, and re-places its neighbours.
- Of all the sets visited, the one with the best Bayesian information criterion is kept:
  ``sum_m n_m log((RSS_0m + F_m) / (RSS_m + F_m)) - K (4 M + 1) log(sum n_m)``. Here
  ``n_m = 4 B_w T`` is the number of independent real samples, ``M`` the number of modes
  and ``K`` the number of steps (one shared time, a complex step and a complex kink per
  mode). ``F_m = 1e-3`` of the mode's energy is a model floor, so that a misfit at the
  1e-4 level does not pay for a spurious step on noise-free records.
- The kept times are searched again (one sweep, two rounds: the times' precision; here
  each trial is a warm-started fit of every mode, 10 iterations to a relative tolerance
  of 1e-5) and the shapes fitted from all sign starts (up to 16).

Two steps close together can be worth more than either alone: an exit that cancels the
free vibration another exit left.

Status and measured numbers
---------------------------
The fit is on by default (``EstimatorConfig.amplitude_steps``). It runs only when some
mode's phase turns against the carrier model (``step_shapes.STEP_PHASE_SPREAD_RAD``), so a
passage with one vehicle on the deck is untouched: the nine Table-1 values stay
>= 0.9999. Measured with ``tests/test_accuracy_paper.py`` and ``tests/test_events.py``:

- ``paper_traffic`` seeds 0-5: the paper measure (18 values) has median 0.99996 and
  worst 0.99980 (seed 2 mode 2; seed 1 has three exits within 1.3 s, one nearly cancels
  mode 1's vibration: 0.99985-0.99989 for modes 1 and 3). All 18 are >= 0.999; the
  envelope alone gives median 0.981, worst 0.62.
- Closed-form records with steps in all three modes: one step (equal and unequal
  amplitudes), two steps, and a near-cancelling step (|Q| to a tenth). Every shape is
  >= 0.9999 and every step time within 0.01 s, with no spurious step.
- Cost: ~220 refinements (:meth:`.steps.model.StepMode.refine`, ~4,500 columns through ``G``; seed
  1, three steps: ~290 and ~7,900) per ``paper_traffic`` passage, in a numba kernel
  (:func:`.steps.kernel.refine_kernel`, radix-2 FFT for ``G``, two stages per pass; ``pipeline``
  pads to a power of two). The cost is arithmetic (512-point FFTs and small dense algebra), so it
  scales with the number of trials: the searches' parabolas and the sign starts. A
  Levenberg-Marquardt iteration stops without a trial where the reduction its linear model predicts
  is below the tolerance, and a fit stops without a new Jacobian where the last one (after a step
  it predicted well) predicts that much for the next step. The first call in a process compiles the
  kernel (seconds, once: the compiled code is cached on disk, ``NUMBA_CACHE_DIR``). The
  phase-spread gate keeps all of it off the paper passage (``tests/bench/bench_estimator.py``
  prints both and their ratio). A Gauss-Newton step over all the step times at once in place of the
  parabola searches needs fewer fits, but the criterion is not quadratic over the search span
  (seeds 1, 2 and 8 fall below 0.999); fewer sign starts (one per set on the path, none on the
  backward path, or 4 of 16 in the final fit) or fewer screening iterations in the final fit (the
  near-cancelling record's sign pattern ranks last after one iteration, first after three) lose
  closed-form cases or seed 1; final-sweep trials of one iteration, one final round, or the path
  searched at 6 baseband samples per Hz lose up to 2e-3 on seeds 1 and 4.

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
import numpy as np

from .steps.kernel import fft_plan as _fft_plan, g_rows as _g_rows  # noqa: F401
from .steps.kernel import refine_kernel as _refine_kernel  # noqa: F401
from .steps.model import baseband_gain, spline_basis, StepFit, StepMode, vehicle_transfer
from .steps.search import fit_steps

__all__ = ['StepFit', 'StepMode', 'baseband_gain', 'fit_steps', 'spline_basis',
           'vehicle_transfer', 'warm_up']

#: the model of one mode under its former name
_Mode = StepMode


def warm_up() -> bool:
    """
    Compile (or load from the numba cache) the refinement kernel on a tiny synthetic mode.

    A long-running process (the estimator node) calls this once at start-up, so the first
    traffic passage is not delayed by the compilation (seconds on an empty cache, ~50 ms
    from it) and the kernel's memory is there from the start.

    Returns
    -------
    bool
        True when the compiled kernel ran (False: numba missing, numpy path only).

    """
    fs_b, n, nfft, v, length = 20.0, 64, 64, 3.0, 10.0
    t = np.arange(n) / fs_b
    nu = np.fft.fftfreq(nfft, 1.0 / fs_b)
    mode = StepMode(w=np.exp(1j * t) * np.sin(np.pi * np.clip(v * t / length, 0.0, 1.0)),
                    x_m=v * t, t_s=t, i0=0, i1=n, gain=1.0 / (1.0 + (nu / 1.5) ** 8),
                    length_m=length, knot_spacing_m=v / 0.5, window=(0, n),
                    supported_ends=True, drift_terms=0, fs_b_hz=fs_b, half_width_hz=1.5,
                    transients_s=(0.0, length / v), drift_knot_s=length / v / 3)
    if not mode.compiled:
        return False
    mode.refine([1.5], mode.starts([1.5])[0], compiled=True)
    return True
