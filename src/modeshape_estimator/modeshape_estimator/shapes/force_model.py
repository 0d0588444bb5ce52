"""
The force-model methods ``contact_fm`` and ``residual_fm``: the road's pumping modelled.

Each bridge mode is fitted as a modal oscillator driven by the measured wheel forces
``m (g + a_j)`` at the wheels' measured chainages, weighted by the unknown shape itself
(:func:`.force_model_fit.force_model_shape`). It explains what the other methods cannot:
bridge vibration that the road pumps in along the crossing (amplitude growing 10-30x on
ISO class A), and the decay of a damped bridge's free vibration. Before any fit, a mode
whose modal amplitude, driven by the measured wheel forces with the starting shape, is
predicted steady (< ``STEADY_PREDICT``; no damping probe explains the band better than
none) keeps the regression's shape (a free vibration, e.g. mode 3 on ISO class A, predicts
1.7-2.4, pumped modes >= 6). Where the fitted modal amplitude is steady (ratio <
``STEADY_RATIO``) or the model misfits (> ``FIT_LIMIT``), the regression's shape is kept;
the regression runs only for the modes that need it (kept, or as a starting shape).

Needs the vehicle's masses, no unmeasured traffic, the bridge at rest before the first
wheel enters. The fit is only as good as its starting basin: starts are
``sin(n pi x / L)`` (``n`` from the mode numbers), the regression's shape and optional
``start_shapes`` (e.g. FE modes); on a two-span rough road the default starts miss modes 2
and 4, FE starts reach >= 0.997.

Measured (``driveby_studies.methods_study``): rough road, two sprung masses 0.725 m apart,
``residual_fm`` over 10 roads median 1.0000 / 0.9999 / 1.0000, worst 0.9999 / 0.9996 /
0.9999; bridge damping 2 % with a 1 ug/rtHz sensor, ``contact_fm`` models the decay of
mode 1 (0.996 / 0.9997 / 0.9997 at 4 / 8 / 16 m/s, paper 0.858 / 0.956 / 0.988); from 10
ug/rtHz on, the band's noise hides the decay and it falls back to ``contact_ls``.
"""
from __future__ import annotations

import numpy as np

from ..envelope import pass_band
from .force_model_fit import (_fm_fit, _fm_prepare, _fm_start, FIT_LIMIT, FM_BAND_FRACTION,
                              FM_GRAVITY, FM_GUESSES, FM_ITERATIONS, FM_SEARCH, GOOD_FIT,
                              STEADY_PREDICT, STEADY_RATIO)
from .regression import _intervals, Component, contact_preprocessed, Preprocessed, \
    regress_modes
from .registry import register, RawShapes, ShapeRequest
from .residual import residual_preprocessed

__all__ = ['force_model_modes']


def _force_model(pre, passage, vehicle, regress, k, freqs, modes, v_mean, fs, length,
                 zeta, start_shape=None, *, residual=False):
    """
    Mode ``k`` by the force model; ``regress()`` gives the regression's component.

    The regression (its carrier track and fit) is computed only where it is needed: as
    the answer (steady free vibration, misfit) or as a starting shape after the others.
    The band is centred on the given frequency ``freqs[k]`` (the model fits the bare
    bridge's frequency; the regression's loaded carrier moves with the road's pumping).
    """
    f_given = freqs[k]
    others = [g for j, g in enumerate(freqs) if j != k]
    band = pass_band(f_given, modes[k], v_mean, length, neighbours_hz=others, fs_hz=fs)
    # the model explains the whole mode (quasi-static part included): a wider band helps
    half = max(band.half_width_hz, min([FM_BAND_FRACTION * f_given]
                                       + [0.3 * abs(f_given - g) for g in others]))
    band = band._replace(lo_hz=f_given - half, hi_hz=f_given + half, half_width_hz=half)
    grid = np.linspace(0.0, length, 201)

    def start(xq):
        init = regress().signed_at(grid)
        scale = float(np.max(np.abs(init))) or 1.0
        return np.interp(xq, grid, init / scale)

    def sine(xq):
        return np.sin(modes[k] * np.pi * np.asarray(xq) / length)
    acc = np.asarray(passage.accel_m_s2, dtype=np.float64)
    x = np.asarray(passage.chainage_m, dtype=np.float64)
    best = None
    guesses = {'regression': start, 'sine': sine}
    tried = [guesses[g] for g in FM_GUESSES]
    if start_shape is not None:
        tried.insert(0, start_shape)
    # the decimated record, its band and the bases do not depend on the start: once
    intervals = _intervals(k, np.asarray(freqs, dtype=float), v_mean, length)
    prep = _fm_prepare(pre.signal, x, acc, fs, (band.lo_hz, band.hi_hz), length, vehicle,
                       intervals, FM_GRAVITY, residual)
    for i, guess in enumerate(tried):
        fit = _fm_fit(_fm_start(prep, guess), f_given, zeta=zeta, iterations=FM_ITERATIONS,
                      search=FM_SEARCH, steady_below=STEADY_PREDICT if i == 0 else None)
        if not np.isfinite(fit.residual):
            return regress()    # a steady free vibration: the regression's model holds
        if best is None or fit.residual < best.residual:
            best = fit
        if best.residual < GOOD_FIT:
            break
    if best.amplitude_ratio < STEADY_RATIO or best.residual > FIT_LIMIT:
        # the bridge vibrates with a steady amplitude (a free vibration set off at entry):
        # the regression's model holds and is the better-conditioned estimate; or the force
        # model does not explain the band (traffic, unknown forces): keep the regression
        return regress()
    return Component(best.frequency_hz, best.coef.astype(complex), best.knots, 0.0)


def force_model_modes(req: ShapeRequest, pre: Preprocessed, *, residual: bool) -> RawShapes:
    """
    Shapes of every mode of ``req`` by the force model on ``pre``'s signal.

    Parameters
    ----------
    req : ShapeRequest
        The passage (``residual``: two sprung masses), the coarse frequencies, the
        chainages, ``zeta`` and ``start_shapes``.
    pre : Preprocessed
        Contact acceleration of mass 0, or the residual of masses 0 and 1.
    residual : bool
        ``pre`` is the residual.

    Returns
    -------
    RawShapes

    """
    p = req.passage
    freqs = list(req.frequencies_hz)
    modes = req.numbers()
    i0, i1 = int(p.entry_index), int(p.exit_index)
    v_mean = float(np.mean(np.asarray(p.speed_m_s, dtype=np.float64)[i0:i1]))
    starts = req.start_shapes

    def solve(k, regress):
        return _force_model(pre, p, req.vehicle, regress, k, freqs, modes, v_mean,
                            float(p.fs_hz), float(p.bridge_length_m), req.zeta,
                            None if starts is None else starts[k], residual=residual)
    return regress_modes(req, pre, solve)


@register('contact_fm', summary='contact response, modal force model',
          description='contact-point acceleration, modal force model of the wheels')
def contact_fm(req: ShapeRequest) -> RawShapes:
    """Return the force-model shapes of the contact acceleration."""
    return force_model_modes(req, contact_preprocessed(req), residual=False)


@register('residual_fm', summary='residual of two sprung masses, modal force model',
          description='residual of two sprung masses, modal force model', masses=2)
def residual_fm(req: ShapeRequest) -> RawShapes:
    """Return the force-model shapes of the residual of two sprung masses."""
    return force_model_modes(req, residual_preprocessed(req), residual=True)
