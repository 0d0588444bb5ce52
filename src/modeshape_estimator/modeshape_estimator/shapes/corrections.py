"""
The paper's method and its corrections (paper Sec. 4): shapes from the baseline's envelope.

``paper``
    The pipeline itself (band-pass, Hilbert envelope, carrier fit, signed component), as
    ``request.baseline()`` gives it: one code path for the baseline.
``speed``
    Eq. 35: ``R_A = alpha (1 - S_n^2) / (1 - alpha^2 S_n^2)`` with ``alpha = v(t) / v_ref``
    from the measured speed; the envelope is divided by ``R_A``.
``amplification``
    Eqs. 36-38: ``R_m = sqrt(1 + 16 S_n^2 / ((1 - S_n^2)^2 sin^2(n pi x / L)))`` (simply
    supported span); the envelope is divided by ``R_m``.

The corrections act on the envelope and take the signs of the baseline's shape. Measured
(``driveby_studies.methods_study``): with the speed varying +/- 20 % the bridge's free
vibration keeps the amplitude it got at entry and ``R_A`` *distorts* the envelope (1.0000
-> 0.99); ``R_m`` at 16 m/s helps modes 2-3 (0.9995 / 0.9989 -> 0.9996 / 0.9996) and
over-corrects mode 1 (0.9998 -> 0.9984).
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..passage import Passage

from .registry import register, RawShapes, ShapeRequest

__all__ = ['amplification_factor', 'correct_amplification', 'correct_speed',
           'corrected_shapes', 'speed_parameter', 'speed_ratio_factor']


def speed_parameter(mode: int, speed_m_s: ArrayLike, length_m: float,
                    f_hz: float) -> np.ndarray:
    """Speed parameter ``S_n = n pi v / (L w_n)`` (paper Eq. 19)."""
    return mode * np.asarray(speed_m_s) / (2.0 * length_m * f_hz)


def speed_ratio_factor(alpha: ArrayLike, s_n: float) -> np.ndarray:
    """Paper Eq. 35: ``R_A = alpha (1 - S_n^2) / (1 - alpha^2 S_n^2)``."""
    alpha = np.asarray(alpha, dtype=np.float64)
    return alpha * (1.0 - s_n ** 2) / (1.0 - alpha ** 2 * s_n ** 2)


def correct_speed(envelope: ArrayLike, speed_m_s: ArrayLike, mode: int, length_m: float,
                  f_hz: float, *, reference_speed_m_s: Optional[float] = None) -> np.ndarray:
    """Divide an envelope by ``R_A`` of its measured speed history (paper Eqs. 34-35)."""
    v = np.asarray(speed_m_s, dtype=np.float64)
    vref = float(np.mean(v)) if reference_speed_m_s is None else float(reference_speed_m_s)
    s_n = float(speed_parameter(mode, vref, length_m, f_hz))
    return np.asarray(envelope) / speed_ratio_factor(v / vref, s_n)


def amplification_factor(x_m: ArrayLike, mode: int, s_n: float, length_m: float, *,
                         min_sin: float = 0.05) -> np.ndarray:
    """Paper Eq. 38: ``R_m`` at chainages ``x_m`` (``|sin|`` floored at ``min_sin``)."""
    sn = np.maximum(np.abs(np.sin(mode * np.pi * np.asarray(x_m) / length_m)), min_sin)
    return np.sqrt(1.0 + 16.0 * s_n ** 2 / ((1.0 - s_n ** 2) ** 2 * sn ** 2))


def correct_amplification(envelope: ArrayLike, x_m: ArrayLike, mode: int, speed_m_s: float,
                          length_m: float, f_hz: float) -> np.ndarray:
    """Divide an envelope by the paper's amplification factor ``R_m`` (Eqs. 36-38)."""
    s_n = float(speed_parameter(mode, speed_m_s, length_m, f_hz))
    return np.asarray(envelope) / amplification_factor(x_m, mode, s_n, length_m)


def corrected_shapes(mode_results: Sequence, positions: np.ndarray, passage: Passage,
                     mode_numbers: Optional[Sequence[int]], corrections: tuple) -> RawShapes:
    """
    Shapes, envelopes and frequencies of the pipeline's modes after ``corrections``.

    Parameters
    ----------
    mode_results : sequence of ModeResult
        The baseline's modes.
    positions : ndarray
        Chainages of their samples, m.
    passage : passage.Passage
        The passage (measured chainage and speed of column 0).
    mode_numbers : sequence of int or None
        Half-waves of each mode (None: the baseline's own numbers).
    corrections : tuple of str
        ``'speed'`` (Eq. 35) and / or ``'amplification'`` (Eqs. 36-38).

    Returns
    -------
    RawShapes
        Without corrections the pipeline's signed shape; with them the corrected envelope
        with the signs of that shape.

    """
    i0, i1 = int(passage.entry_index), int(passage.exit_index)
    x = np.asarray(passage.chainage_m, dtype=np.float64)
    x0 = x[:, 0] if x.ndim == 2 else x
    speed = np.asarray(passage.speed_m_s, dtype=np.float64)
    v_at = np.interp(positions, x0[i0:i1], speed[i0:i1])
    length = float(passage.bridge_length_m)
    shapes, amps, f_out = [], [], []
    for k, m in enumerate(mode_results):
        n = mode_numbers[k] if mode_numbers is not None else m.mode
        e = np.asarray(m.envelope, dtype=np.float64)
        if 'speed' in corrections:
            e = correct_speed(e, v_at, n, length, m.frequency_hz)
        if 'amplification' in corrections:
            e = correct_amplification(e, positions, n, float(np.mean(v_at)), length,
                                      m.frequency_hz)
        shape = np.asarray(m.shape, dtype=np.float64)
        shapes.append(np.where(shape < 0, -e, e) if corrections else shape)
        amps.append(e)
        f_out.append(m.frequency_hz)
    return RawShapes(f_out, shapes, amps)


def _on_baseline(req: ShapeRequest, corrections: tuple) -> RawShapes:
    return corrected_shapes(req.baseline().modes, req.positions_m, req.passage,
                            req.mode_numbers, corrections)


@register('paper', summary='band-pass + Hilbert envelope, the seed paper',
          description='seed paper: band-pass + Hilbert envelope of the body acceleration',
          needs_vehicle=False)
def paper(req: ShapeRequest) -> RawShapes:
    """Return the baseline's own shapes (the seed paper's method)."""
    return _on_baseline(req, ())


@register('speed', summary='Eq. 35 correction',
          description='paper + speed correction R_A (Eq. 35) with the measured speed',
          needs_vehicle=False)
def speed(req: ShapeRequest) -> RawShapes:
    """Return the baseline's envelope divided by ``R_A`` (Eq. 35), with its signs."""
    return _on_baseline(req, ('speed',))


@register('amplification', summary='Eqs. 36-38 correction',
          description='paper + amplification correction R_m (Eqs. 36-38)',
          needs_vehicle=False)
def amplification(req: ShapeRequest) -> RawShapes:
    """Return the baseline's envelope divided by ``R_m`` (Eqs. 36-38), with its signs."""
    return _on_baseline(req, ('amplification',))
