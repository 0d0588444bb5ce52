"""
Many passages of a two-axle vehicle combined: one bridge model fitted to all of them at once.

What is common and what is not
-------------------------------
Over one bridge the passages share the bridge: each mode's unloaded frequency, damping
and mass-normalised shape ``psi = sum_a c_a sin(a pi x / L)``. What differs is the road
under the wheels (a wheel path wanders laterally, so every passage meets its own profile:
an independent draw) and with it the wheel forces, which the vehicle model measures
(:func:`~.contact.wheel_forces_n`). Given its forces, a passage's model is fixed by the
shared parameters alone (the bridge at rest before the vehicle arrives, as the single
fit of :mod:`.model_fit` has it; no free amplitude, phase or initial state is left), so the
passages' residuals stack into one least-squares problem in ``theta = (f, zeta, c)``
per mode. Its solution weights each passage by what it says about ``theta`` (its
Jacobian; a passage whose road cancellation left more error weighs in with its residual),
which an average of per-passage shapes would do only after weights of its own; with
independent road errors the error of the common estimate falls as ``1 / sqrt(N)``.

Partial results
---------------
Each step needs from a passage only small sums, so the passages' records stay where they
are (:mod:`modeshape_estimator.multipass_partials`: :class:`~..multipass_partials.LocalStages`
here, :class:`~..multipass_partials.DaskStages` next to passages held by Dask workers):

1. its loaded (coupled) frequencies, picked from its road-cancelled contact signal near the
   given ones when it was built (:func:`wheel_passage`); their median over the passages
   gives the bands and basis sizes of every passage (:func:`.model_fit.band_edges_hz`,
   :func:`.model_fit.basis_size`);
2. per mode, the scan of :mod:`.model_fit` over the unloaded frequency: ``y.y``, ``y.t``
   and ``t.t`` per trial, summed (one shape scale for all passages);
3. the linear shape update: the normal equations ``A^T A``, ``A^T t``, summed;
4. Levenberg-Marquardt on the summed Gauss-Newton normal equations ``J^T J``, ``J^T r``,
   ``r^T r`` (Marquardt's diagonal scaling; one map per trial point, the step solved here).

Every sum folds the passages in their order, starting from the first, so a cluster gives
the serial result bit for bit.

Directions: a crossing from ``L`` to 0 is a forward crossing of the mirrored deck
``x' = L - x``, and ``sin(a pi x / L) = (-1)^(a + 1) sin(a pi x' / L)``: the record is kept
in its mirrored frame and its basis rows change sign accordingly, so passages in both
directions fit one shape. No rclpy here.
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError, InsufficientDataError
from ..multipass_partials import passage_set
from ..reference import mac, paper_mac
from ..shapes.contact import band_limit_hz
from .identify import road_cancelled
from .contact import wheel_forces_n
from .model_fit import (_Band, _factors, _Spectra, band_edges_hz, basis_size, LM_TOL,
                        RATE_PER_EDGE, RESHAPE_ROUNDS, SCAN_STEP, SHIFT_SAFETY, WheelRecord)
from .two_axle import contact_passage, loaded_frequencies

__all__ = ['combine_two_axle', 'CombinedMode', 'CombinedTwoAxle', 'WheelPassage',
           'wheel_passage']

#: Most Levenberg-Marquardt trial points of one mode (each one map over the passages)
LM_TRIALS = 60
#: Marquardt parameter at the start, and its factors after a rejected / accepted step
LM_START, LM_UP, LM_DOWN = 1e-3, 4.0, 3.0


class WheelPassage(NamedTuple):
    """
    One passage of a two-axle vehicle, as the combination reads it.

    Attributes
    ----------
    record : WheelRecord
        Wheel forces and contact accelerations; chainages in the forward frame (mirrored,
        ``L - x``, for a reverse crossing).
    mirrored : bool
        The crossing ran from ``L`` to 0.
    loaded_hz : ndarray
        Loaded frequencies picked near the given ones, Hz (NaN where none was found).
    passage : Passage or None
        The passage cut from the main stream (its summary), if any.
    source, index
        Where it comes from.

    """

    record: WheelRecord
    mirrored: bool
    loaded_hz: np.ndarray
    passage: Any = None
    source: str = ''
    index: Any = 0

    @property
    def bridge_length_m(self) -> float:
        """Bridge length the passage crosses, m."""
        return float(self.record.length_m)


def wheel_passage(streams: Any, vehicle: Any, frequencies_hz: Sequence[float], *,
                  gravity_m_s2: float = 9.81, passage: Any = None, source: str = '',
                  index: Any = 0) -> WheelPassage:
    """
    Return the :class:`WheelPassage` of one crossing's accelerometer streams.

    Parameters
    ----------
    streams : WheelStreams
        The crossing's accelerometers and wheel chainages (either direction).
    vehicle : TwoAxleParams, mapping or TwoAxleVehicle-like
        The vehicle model.
    frequencies_hz : sequence of float
        Coarse bridge frequencies, Hz, ascending (the loaded ones are picked near them in
        the front-minus-rear contact signal, the road cancelled).
    gravity_m_s2 : float
        Gravity for the static wheel loads, m/s^2.
    passage : Passage, optional
        The passage cut from the main stream (kept for its summary).
    source, index
        Where it comes from.

    Returns
    -------
    WheelPassage

    Raises
    ------
    ConfigError
        For a bad vehicle or frequencies.

    """
    given = np.asarray(frequencies_hz, dtype=np.float64)
    if given.size == 0 or not np.all(given > 0) or np.any(np.diff(given) <= 0):
        msg = f'frequencies_hz={list(given)} must be positive and ascending'
        raise ConfigError(msg)
    x = np.asarray(streams.chainage_m, dtype=np.float64)
    length = float(streams.bridge_length_m)
    mirrored = bool(x[-1, 0] < x[0, 0])
    if mirrored:
        streams = streams._replace(chainage_m=length - x)
    p, u = contact_passage(streams, vehicle, band_limit_hz(streams.fs_hz, given))
    found = loaded_frequencies(road_cancelled(u, p), p, given)
    loaded = np.full(given.size, np.nan)
    loaded[:min(found.size, given.size)] = found[:given.size]
    force = wheel_forces_n(streams.body_accel_m_s2, streams.body_positions_m, streams.fs_hz,
                           vehicle, axle_accel_m_s2=streams.axle_accel_m_s2,
                           gravity_m_s2=gravity_m_s2)
    rec = WheelRecord(float(streams.fs_hz), np.asarray(streams.chainage_m, dtype=np.float64),
                      force, u, length)
    return WheelPassage(rec, mirrored, loaded, passage, str(source), index)


def recorded_passage(passage: Any, ws: Any, setup: Any,
                     frequencies_hz: Sequence[float]) -> WheelPassage:
    """
    Return the :class:`WheelPassage` of a crossing cut from a recorded drive.

    ``ws`` its :func:`~.from_record.wheel_streams`, ``setup`` the record's
    :class:`~.from_record.TwoAxleSetup`. A reverse crossing's wheel streams are in travel
    chainage; its wheels are put back in bridge chainage (the rear wheel a wheelbase
    *above* the front one), where :func:`wheel_passage` finds it mirrored.
    """
    from ..passage.record import Direction
    if passage.direction != Direction.FORWARD:
        ws = ws._replace(chainage_m=float(ws.bridge_length_m) - ws.chainage_m)
    return wheel_passage(ws, setup.vehicle, frequencies_hz, gravity_m_s2=setup.gravity_m_s2,
                         passage=passage, source=passage.source, index=passage.index)


@dataclasses.dataclass(frozen=True)
class CombinedMode:
    """
    One mode of the combination.

    ``frequency_hz`` is the unloaded one (the bridge alone), ``loaded_frequency_hz`` the
    median of the passages' loaded ones; ``shape`` signed, max |value| = 1, at
    ``positions_m``, ``envelope`` ``|psi|`` (kg^-1/2) and ``std`` the standard error of
    ``shape`` from the fit's covariance; ``residual``, ``condition``, ``frequency_std_hz``
    as :class:`~.model_fit.ModeFit` over all passages.
    """

    mode: int
    frequency_hz: float
    loaded_frequency_hz: float
    damping_ratio: float
    positions_m: tuple
    shape: tuple
    envelope: tuple
    std: tuple
    coefficients: tuple
    residual: float
    condition: float
    frequency_std_hz: float
    band_hz: tuple
    n_passages: int
    mac: Optional[float] = None
    paper_mac: Optional[float] = None
    reference_shape: Optional[tuple] = None

    def to_dict(self):
        """Return a JSON-safe mapping."""
        def safe(v):
            if isinstance(v, tuple):
                return [safe(x) for x in v]
            return None if isinstance(v, float) and not np.isfinite(v) else v
        return {k: safe(v) for k, v in self.__dict__.items()}


@dataclasses.dataclass(frozen=True)
class CombinedTwoAxle:
    """The combination: one :class:`CombinedMode` per mode, and what was combined."""

    n_passages: int
    modes: tuple
    warnings: tuple = ()
    passage_ids: tuple = ()
    mirrored: int = 0

    def to_dict(self):
        """Return a JSON-safe mapping (schema ``modeshape_estimator/multipass_two_axle/v1``)."""
        return {'schema': 'modeshape_estimator/multipass_two_axle/v1',
                'n_passages': self.n_passages, 'reverse_passages': self.mirrored,
                'modes': [m.to_dict() for m in self.modes], 'warnings': list(self.warnings),
                'passage_ids': list(self.passage_ids)}


# --- per-passage stages (run where the passage is) -------------------------------------

def _signs(size: int, mirrored: bool) -> np.ndarray:
    """Signs of the basis rows in a passage's frame (module notes: directions)."""
    a = np.arange(1, size + 1)
    return np.where(mirrored & (a % 2 == 0), -1.0, 1.0)


def _problems(wp: WheelPassage, *, bands, sizes, rate_per_edge, cancel_road):
    """Per mode, the passage's :class:`~.model_fit._Band` (stays where the passage is)."""
    rec = wp.record
    x = np.asarray(rec.chainage_m, dtype=np.float64)
    advance = None
    if cancel_road:
        duration = (x.shape[0] - 1) / float(rec.fs_hz)
        advance = (abs(float(np.median(x[:, 0] - x[:, 1]))) * duration
                   / abs(x[-1, 0] - x[0, 0]))
    multiple = int(np.lcm.reduce([np.prod(_factors(float(rec.fs_hz), b[1], rate_per_edge))
                                  for b in bands]))
    spectra = _Spectra(rec, max(sizes), advance, multiple if multiple <= x.shape[0] // 8 else 1)
    s = _signs(max(sizes), wp.mirrored)
    spectra.basis = spectra.basis * s[:, None, None]
    spectra.forcing = spectra.forcing * s[:, None]
    return tuple(_Band(spectra, b, n, rate_per_edge) for b, n in zip(bands, sizes))


def _loaded(wp: WheelPassage):
    return np.asarray(wp.loaded_hz, dtype=np.float64)


def _crossing(wp: WheelPassage):
    """Time the vehicle spends on the deck, s, and its mean speed, m/s."""
    rec = wp.record
    x = np.asarray(rec.chainage_m, dtype=np.float64)
    on = np.any((x >= 0.0) & (x <= float(rec.length_m)), axis=1)
    if on.sum() < 2 or on[0] or on[-1]:
        msg = (f'{wp.source}#{wp.index}: the record must hold the whole crossing: both '
               f'wheels off the deck at its start and end')
        raise InsufficientDataError(msg)
    t = on.sum() / float(rec.fs_hz)
    return t, (float(rec.length_m) + abs(float(np.median(x[:, 0] - x[:, 1])))) / t


def _apparent_mass(wp, probs, *, k):
    return probs[k].apparent_mass_kg


def _scan_part(wp, probs, *, k, known, freqs, coef):
    yy, yt, tt = probs[k].without(known).scan_sums(np.asarray(freqs), np.asarray(coef))
    return np.r_[yy, yt, tt]


def _fit_part(wp, probs, *, k, known, theta):
    """``y.y``, ``y.t``, ``t.t`` of the mode ``theta`` (its best common scale)."""
    p = probs[k].without(known)
    y = p.predict(np.asarray(theta))
    return np.array([np.sum(y * y), np.sum(y * p.target), np.sum(p.target * p.target)])


def _shape_part(wp, probs, *, k, known, theta):
    a, b = probs[k].without(known).shape_normal(np.asarray(theta))
    return np.concatenate([a.ravel(), b])


def _normal_part(wp, probs, *, k, known, theta):
    """Gauss-Newton partial: ``J^T J``, ``J^T r``, ``r^T r``, ``t^T t``, residuals."""
    p = probs[k].without(known)
    theta = np.asarray(theta)
    r = (p.predict(theta) - p.target).ravel()
    jac = p.jacobian(theta)
    return np.concatenate([np.einsum('mi,mj->ij', jac, jac).ravel(),
                           np.einsum('mi,m->i', jac, r),
                           [np.sum(r * r), np.sum(p.target * p.target), r.size]])


def _add(acc, part):
    return part if acc is None else acc + part


# --- the combination (here: small sums only) -------------------------------------------

class _Joint:
    """The passages' problems of one combination, and the sums over them."""

    def __init__(self, stages, handles, problems):
        self.stages, self.handles, self.problems = stages, handles, problems
        #: theta of the modes fitted so far, taken from the later modes' targets
        self.known = ()

    def total(self, fn, **constants):
        """Return ``fn``'s partials summed over the passages in their order."""
        parts = self.stages.map(fn, self.handles, self.problems, **constants)
        (out,) = self.stages.gather([self.stages.fold(_add, parts)])
        return out

    def scan(self, k, freqs, coef):
        """Relative residual of the undamped mode at each frequency (one common scale)."""
        n = len(freqs)
        t = self.total(_scan_part, k=k, known=self.known, freqs=tuple(map(float, freqs)),
                       coef=tuple(map(float, coef)))
        yy, yt, tt = t[:n], t[n:2 * n], t[-1]
        return 1.0 - yt * np.abs(yt) / np.maximum(yy * tt, 1e-300)

    def scaled(self, k, theta):
        """``theta`` with the shape scaled to fit all passages best."""
        yy, yt, _ = self.total(_fit_part, k=k, known=self.known, theta=tuple(map(float, theta)))
        out = np.array(theta, dtype=np.float64)
        out[2:] *= np.sqrt(abs(yt / max(yy, 1e-300)))
        return out

    def reshaped(self, k, theta):
        """``theta`` with the shape that fits all passages given its modal histories."""
        size = len(theta) - 2
        t = self.total(_shape_part, k=k, known=self.known, theta=tuple(map(float, theta)))
        d = np.linalg.solve(t[:size * size].reshape(size, size), t[size * size:])
        out = np.array(theta, dtype=np.float64)
        c = out[2:]
        out[2:] = d * np.sqrt(np.sqrt(np.sum(c * c)) / max(np.sqrt(np.sum(d * d)), 1e-300))
        return out

    def normal(self, k, theta):
        """Return the summed ``(J^T J, J^T r, r^T r, t^T t, residuals)`` at ``theta``."""
        n = len(theta)
        t = self.total(_normal_part, k=k, known=self.known, theta=tuple(map(float, theta)))
        return t[:n * n].reshape(n, n), t[n * n:n * n + n], t[-3], t[-2], t[-1]


def _start_frequency(joint, k, loaded_hz, coef, half_width_hz, crossing_s):
    """Scan of :mod:`.model_fit` on the summed sums: the unloaded frequency's start."""
    step = SCAN_STEP / crossing_s
    half = max(1, int(np.ceil(half_width_hz / step)))
    grid = np.arange(-half, half + 1)
    coarse = grid[grid % 2 == 0]
    cost = joint.scan(k, loaded_hz + step * coarse, coef)
    best = int(coarse[int(np.argmin(cost))])
    near = np.array([i for i in (best - 1, best + 1) if abs(i) <= half])
    cand = np.r_[best, near]
    cost = np.r_[np.min(cost), joint.scan(k, loaded_hz + step * near, coef)]
    return loaded_hz + step * float(cand[int(np.argmin(cost))])


def _levenberg_marquardt(joint, k, theta):
    """Refine ``theta`` on the summed normal equations; return it and them (module notes)."""
    cur = joint.normal(k, theta)
    lam = LM_START
    for _ in range(LM_TRIALS):
        a, g, cost = cur[0], cur[1], cur[2]
        d = np.where(np.diag(a) > 0, np.diag(a), 1.0)
        step = np.linalg.solve(a + lam * np.diag(d), -g)
        trial = theta + step
        new = joint.normal(k, trial)
        if new[2] < cost:
            small = (cost - new[2] <= LM_TOL * cost or np.sqrt(np.sum(step * step * d))
                     <= LM_TOL * (LM_TOL + np.sqrt(np.sum(theta * theta * d))))
            theta, cur, lam = trial, new, lam / LM_DOWN
            if small:
                break
        else:
            lam *= LM_UP
            if lam > 1e12:
                break
    return theta, cur


def _trust(normal):
    """Relative residual, condition number, covariance of ``theta``."""
    a, _, cost, tt, m = normal
    norms = np.sqrt(np.where(np.diag(a) > 0, np.diag(a), 1.0))
    eig = np.linalg.eigvalsh(a / np.outer(norms, norms))
    cond = float(np.sqrt(eig[-1] / eig[0])) if eig[0] > 0 else np.inf
    cov = np.linalg.pinv(a) * (cost / max(1.0, m - a.shape[0]))
    return float(np.sqrt(cost / max(tt, 1e-300))), cond, cov


def _mode(k, number, theta, normal, loaded_hz, band, positions, length, n_p, ref):
    """Return the :class:`CombinedMode` of a fitted ``theta``."""
    from .modal_model import sine_basis
    resid, cond, cov = _trust(normal)
    c = theta[2:]
    basis = sine_basis(positions, length, c.size).T                   # (P, K)
    psi = basis @ c
    start = np.sin(number * np.pi * positions / length)
    sign = -1.0 if np.sum(psi * start) < 0.0 else 1.0
    peak = max(float(np.max(np.abs(psi))), 1e-300)
    shape = sign * psi / peak
    std = np.sqrt(np.maximum(np.einsum('pk,kl,pl->p', basis, cov[2:, 2:], basis), 0.0)) / peak
    extra = {}
    if ref is not None:
        extra = dict(mac=mac(shape, ref), paper_mac=paper_mac(shape, ref),
                     reference_shape=tuple(map(float, ref)))
    return CombinedMode(number, float(theta[0]), float(loaded_hz), float(theta[1]),
                        tuple(map(float, positions)), tuple(map(float, shape)),
                        tuple(map(float, np.abs(psi))), tuple(map(float, std)),
                        tuple(map(float, c)), resid, cond,
                        float(np.sqrt(max(cov[0, 0], 0.0))), tuple(map(float, band)), n_p,
                        **extra)


def _joint_set(passages):
    """Return (stages, handles, passage ids) of WheelPassages here or held by Dask workers."""
    from ..multipass_partials import LocalStages, RemotePassage
    if not passages:
        msg = 'no two-axle passage to combine'
        raise InsufficientDataError(msg)
    if not any(isinstance(p, RemotePassage) for p in passages):
        bad = [type(p).__name__ for p in passages if not isinstance(p, WheelPassage)]
        if bad:
            msg = f'combine_two_axle takes WheelPassage objects, got {", ".join(sorted(set(bad)))}'
            raise ConfigError(msg)
        return LocalStages(), list(passages), tuple(f'{p.source}#{p.index}' for p in passages)
    ps = passage_set(passages)
    return ps.stages, ps.handles, tuple(f'{s.source}#{s.index}' for s in ps.summaries)


def _start(stages, handles, warnings):
    """Median loaded frequencies (the modes found in some passage), crossing time, speed."""
    found = stages.gather(stages.map(_loaded, handles))
    loaded = np.full((len(found), max(f.size for f in found)), np.nan)
    for row, f in zip(loaded, found):
        row[:f.size] = f
    crossing = np.array(stages.gather(stages.map(_crossing, handles)))
    found = np.isfinite(loaded)
    n_modes = int(np.argmin(np.r_[found.any(axis=0), False]))
    if n_modes == 0:
        msg = 'no passage found the first bridge mode near the given frequencies'
        raise InsufficientDataError(msg)
    for k in range(n_modes):
        if not found[:, k].all():
            warnings.append(f'mode {k + 1}: loaded frequency found in {int(found[:, k].sum())} '
                            f'of {found.shape[0]} passages (median of those)')
    if n_modes < loaded.shape[1]:
        warnings.append(f'mode {n_modes + 1} and above: not found in any passage')
    f = np.nanmedian(loaded[:, :n_modes], axis=0)
    return f, float(np.median(crossing[:, 0])), float(np.median(crossing[:, 1]))


def combine_two_axle(passages: Sequence, *, positions_m: Optional[ArrayLike] = None,
                     reference: Any = None, search: float = 0.1,
                     rate_per_edge: float = RATE_PER_EDGE,
                     cancel_road: bool = True,
                     subtract_fitted: bool = True) -> CombinedTwoAxle:
    """
    Fit one bridge model to all passages of a two-axle vehicle at once (module notes).

    Parameters
    ----------
    passages : sequence of WheelPassage, or of RemotePassage
        Passages over one bridge (:func:`wheel_passage`), here or held by the workers of
        one Dask cluster (``fleet.replay_fleet``); either direction.
    positions_m : array_like, optional
        Chainages of the output shapes, m (default 21 from 0 to L).
    reference : ReferenceModes or array_like, optional
        Reference shapes for MAC (array: (n_modes, len(positions_m))).
    search : float
        Relative half-width of mode 1's unloaded frequency scan around its loaded one
        (higher modes: :mod:`.model_fit`'s coupling rule).
    rate_per_edge : float
        Rate of the fit in upper band edges (:func:`.model_fit.fit_modes`).
    cancel_road : bool
        Fit the front minus the rear wheel at the same chainage (a rough road cancels).
    subtract_fitted : bool
        Take the modes fitted before from each later mode's band (as
        :func:`.model_fit.fit_modes`; False: each mode alone).

    Returns
    -------
    CombinedTwoAxle

    Raises
    ------
    InsufficientDataError
        No passage, a passage without the whole crossing, or no mode found.
    ConfigError
        Objects of another kind, a mix of local and remote passages, or a bad ``search``.

    """
    from ..multipass import _reference_rows
    if not 0.0 < search <= 0.5:
        msg = f'search={search} must be in (0, 0.5]'
        raise ConfigError(msg)
    stages, handles, ids = _joint_set(passages)
    warnings = []
    f, crossing_s, speed = _start(stages, handles, warnings)
    length = float(stages.gather(stages.map(_length, handles))[0])
    pos = (np.linspace(0.0, length, 21) if positions_m is None
           else np.asarray(positions_m, dtype=np.float64))
    refs = _reference_rows(reference, pos)
    bands = band_edges_hz(f)
    numbers = list(range(1, f.size + 1))
    sizes = [basis_size(n, fk, b, speed, length) for n, fk, b in zip(numbers, f, bands)]
    problems = stages.map(_problems, handles, bands=tuple(bands), sizes=tuple(sizes),
                          rate_per_edge=rate_per_edge, cancel_road=cancel_road)
    joint = _Joint(stages, handles, problems)
    n_p = len(handles)
    modes, coupling = [], None
    for k, (fk, band, size, number) in enumerate(zip(f, bands, sizes, numbers)):
        app = joint.total(_apparent_mass, k=k) / n_p
        half = search * fk
        if coupling is not None:
            half = min(half, fk * SHIFT_SAFETY * coupling * app
                       + (number / 2.0 + 2.0) / crossing_s)
        coef = np.zeros(size)
        coef[number - 1] = 1.0
        theta = joint.scaled(k, np.r_[_start_frequency(joint, k, fk, coef, half, crossing_s),
                                      0.0, coef])
        for _ in range(RESHAPE_ROUNDS):
            theta = joint.scaled(k, joint.reshaped(k, theta))
        theta, normal = _levenberg_marquardt(joint, k, theta)
        if coupling is None:
            coupling = abs(fk / theta[0] - 1.0) / max(app, 1e-300)
        ref = refs[k] if refs is not None and k < refs.shape[0] else None
        modes.append(_mode(k, number, theta, normal, fk, band, pos, length, n_p, ref))
        if subtract_fitted:
            joint.known += (tuple(map(float, theta)),)
    mirrored = int(sum(stages.gather(stages.map(_mirrored, handles))))
    return CombinedTwoAxle(n_p, tuple(modes), tuple(warnings), ids, mirrored)


def _length(wp):
    return float(wp.record.length_m)


def _mirrored(wp):
    return bool(wp.mirrored)
