"""
Model-based modal estimate: the known vehicle's measured wheel forces drive a bridge model.

The wheels of a two-axle vehicle feel the deck under them, and their forces on it are
known from the accelerometers and the masses (:func:`~.contact.wheel_forces_n`). Each
bridge mode is then an oscillator of unknown frequency ``w``, damping ``zeta`` and
mass-normalised shape ``psi = sum_a c_a sin(a pi x / L)`` driven by the measured forces
(:mod:`.modal_model`), and is fitted by least squares to the contact-point accelerations of
both wheels at once. The vehicle's mass and dampers enter through the measured forces, so
the fitted ``w`` is the unloaded frequency, while the spectrum of the contact signal shows
the loaded one (the coupled system's).

Each mode is fitted in its own band, between the geometric means of its frequency and its
neighbours' (the top edge a quarter of the last ratio above the top mode; the same
zero-phase gain on the model and the measurement, so the edges bias nothing). The
oscillator is integrated at seven or more samples per upper band edge (the forcing low-passed
first) and compared at three or more. One fit models one mode; the modes are fitted in
ascending order, and the responses of those already fitted (to the same measured forces,
through this band's gain) are taken from each later band's target first
(:meth:`_Band.without`): a lower mode's forced response inside a higher mode's band would
otherwise be fitted as part of that mode's shape. A higher mode's response inside a lower
band is left in the residual.
On a rough road (``cancel_road``) the fitted signal is the front wheel minus the rear one
when it reaches the same chainage, ``d / v`` later (a spectral advance at the mean speed):
the road's profile cancels, the bridge's response, at two other times, does not.

Basis size: a shape term ``sin(a pi x / L)`` crossed at speed ``v`` modulates the mode's
carrier by ``a v / (2 L)`` Hz; it is resolved only while that sideband stays inside the
band, ``a <= 2 L D / v`` with ``D`` the room from the loaded frequency to the nearer band
edge. Within that, a beam's mode ``n`` has ``n`` half-waves plus end layers whose sine
coefficients fall as ``a^-3`` (a clamped end), so ``2 n + 2`` terms hold it to ~1e-3; the
basis size is the smaller of the two.

Start: the loaded frequency has to move to the unloaded one, by up to ``search`` (a
fraction, default 10 %) for a heavy vehicle. The residual of the undamped mode with the
start shape at its best scale (closed form) is scanned on a grid of step ``1 / (2 T)``
(``T`` the time the vehicle spends on the deck; the fit's basin spans about one frequency
resolution ``1 / T``; every other point first, then the best one's two neighbours), the
shape is then updated linearly (:meth:`_Band.reshaped`), and
Levenberg-Marquardt (:func:`scipy.optimize.least_squares`) refines frequency, damping and
shape coefficients. The first mode is scanned over the whole ``search``; its fit gives the
coupling, relative shift per kg of the vehicle's apparent mass in its band (wheel force
over deck acceleration, measured), and a higher mode is scanned over three times the shift
that coupling and its own band's apparent mass predict (first order, the modes of a uniform
deck sharing one modal mass), plus the start's own uncertainty: ``(n / 2 + 2) / T``, the
window's main lobe and the shape's sidebands.

Trust per mode: the residual in the band relative to the measurement, the condition number
of the column-scaled Jacobian, and the frequency's standard error from the Jacobian and the
residual. No rclpy here.
"""
from __future__ import annotations

import copy
from typing import NamedTuple, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft, optimize

from ..errors import ConfigError
from .modal_model import advanced, band_gain, BandOperator, modal_response, sine_basis

__all__ = ['band_edges_hz', 'basis_size', 'fit_modes', 'ModeFit', 'shape_at', 'WheelRecord']

#: Rate of the fitted records per band, in upper band edges (the edges fall as f^-16:
#: what folds into the band is attenuated 1e-3 or more)
RATE_PER_EDGE = 3.0
#: Rate of the modal integration, in upper band edges: the forcing's cubic interpolation
#: is then within ~1e-3 up to the band edge (its error grows as (w dt)^4)
RESPONSE_RATE = 7.0
#: Low-pass of the forcing before decimation, in upper band edges (what it removes drives
#: the mode far from resonance: its response lies outside the band)
FORCING_EDGE = 1.25
#: Step of the frequency scan, in frequency resolutions 1 / T (the fit's basin spans about
#: one resolution)
SCAN_STEP = 0.5
#: Margin on the shift of a higher mode extrapolated from the first (module notes)
SHIFT_SAFETY = 3.0
#: Relative tolerances of Levenberg-Marquardt on the cost and the parameters
LM_TOL = 1e-7
#: Rounds of the linear shape update after the scan
RESHAPE_ROUNDS = 1
#: Largest damping ratio the model takes (the optimiser's trials are clipped to it)
ZETA_LIMIT = 0.5
#: Relative step of the frequency and absolute step of the damping in the Jacobian
_FD_OMEGA, _FD_ZETA = 1e-7, 1e-7


class WheelRecord(NamedTuple):
    """
    What the fit reads: two wheels on one clock (SI units).

    Attributes
    ----------
    fs_hz : float
        Sample rate, Hz.
    chainage_m : ndarray (N, 2)
        Front and rear wheel chainage, m.
    force_n : ndarray (N, 2)
        Wheel forces on the deck, N, positive down.
    contact_m_s2 : ndarray (N, 2)
        Deck acceleration under each wheel, m/s^2 (band-limited above the fitted band).
    length_m : float
        Deck length, m.

    """

    fs_hz: float
    chainage_m: np.ndarray
    force_n: np.ndarray
    contact_m_s2: np.ndarray
    length_m: float


class ModeFit(NamedTuple):
    """One mode of the model-based fit (frequencies in Hz, shape coefficients in kg^-1/2)."""

    mode: int
    frequency_hz: float          # unloaded (the bridge alone)
    loaded_frequency_hz: float   # the start: what the contact signal's spectrum shows
    damping_ratio: float
    coefficients: np.ndarray     # c_a of psi = sum c_a sin(a pi x / L)
    residual: float              # |measured - model| / |measured| in the band
    condition: float             # of the column-scaled Jacobian
    frequency_std_hz: float      # standard error from the Jacobian and the residual
    band_hz: tuple               # (low, high) edges of the fitted band


def band_edges_hz(frequencies_hz: Sequence[float]) -> list:
    """
    Return the fitted band ``(low, high)`` of each mode, Hz (module notes).

    Parameters
    ----------
    frequencies_hz : sequence of float
        Ascending mode frequencies, Hz.

    Returns
    -------
    list of (float, float)

    """
    f = [float(x) for x in frequencies_hz]
    ratio = [b / a for a, b in zip(f, f[1:])] or [2.0]
    edges = [f[0] / np.sqrt(ratio[0])] + [np.sqrt(a * b) for a, b in zip(f, f[1:])]
    edges.append(f[-1] * ratio[-1] ** 0.25)
    return list(zip(edges[:-1], edges[1:]))


def basis_size(mode: int, frequency_hz: float, band_hz: tuple, speed_m_s: float,
               length_m: float) -> int:
    """
    Return the number of sine terms one crossing resolves for ``mode`` (module notes).

    Parameters
    ----------
    mode : int
        Mode number (1 = lowest).
    frequency_hz : float
        Loaded frequency, Hz.
    band_hz : (float, float)
        Fitted band, Hz.
    speed_m_s : float
        Mean speed, m/s.
    length_m : float
        Deck length, m.

    Returns
    -------
    int
        At least ``mode``.

    """
    room = min(frequency_hz - band_hz[0], band_hz[1] - frequency_hz)
    resolved = int(2.0 * length_m * room / max(speed_m_s, 1e-9))
    return max(mode, min(2 * mode + 2, resolved))


def _norm(x: np.ndarray) -> float:
    """Euclidean norm of all elements (no BLAS call: cheap on a busy machine)."""
    return float(np.sqrt(np.sum(np.square(x))))


def _combine(coef: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """
    Return ``sum_a coef[a] rows[a]``.

    numpy's own loops: a multi-threaded BLAS call waits for a busy core, which costs more
    than these sizes gain from it.
    """
    return np.einsum('k,k...->...', coef, rows)


def _gram(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return ``a.T @ b`` of two (m, p) and (m, q) matrices (no BLAS, as :func:`_combine`)."""
    return np.einsum('mi,mj->ij', a, b)


def _factors(fs_hz: float, high_hz: float, rate_per_edge: float) -> tuple:
    """Decimation of the integration (``q``) and of the fit past it (``p``) for one band."""
    q = max(1, int(fs_hz // (max(rate_per_edge, RESPONSE_RATE) * high_hz)))
    return q, max(1, int(fs_hz / q // (rate_per_edge * high_hz)))


class _Spectra:
    """
    The record at its own rate, as spectra that every band reads (one FFT each).

    The transform length is a multiple of ``multiple`` (every band's decimation), so that a
    band reads its records at its own rate from the spectrum's lowest bins (an inverse
    transform that many times shorter; what lies above the new Nyquist rate is dropped, not
    folded in).
    """

    def __init__(self, rec: WheelRecord, size: int, advance_s: Optional[float],
                 multiple: int):
        self.fs = float(rec.fs_hz)
        self.advance = advance_s
        x = np.asarray(rec.chainage_m, dtype=np.float64).T           # (2, N)
        self.n = x.shape[1]
        self.basis = sine_basis(x, rec.length_m, size)               # (K, 2, N)
        force = np.asarray(rec.force_n, dtype=np.float64).T
        self.op = BandOperator(self.n, self.fs, 0.0, self.fs, multiple=multiple)
        self.contact = self.op.spectrum(np.asarray(rec.contact_m_s2, dtype=np.float64).T)
        self.force = self.op.spectrum(force)
        self.forcing = self.op.spectrum(np.einsum('kjn,jn->kn', self.basis, force))

    def decimated(self, spec: np.ndarray, factor: int, *,
                  band_hz: Optional[tuple] = None,
                  advance_s: Optional[float] = None) -> np.ndarray:
        """
        Return the records of spectra ``spec`` at every ``factor``-th sample.

        ``band_hz``: the zero-phase gain of that band (:func:`.band_gain`) applied first;
        ``advance_s``: front minus rear record (:func:`.advanced`).
        """
        nfft = self.op.nfft
        short = nfft // factor if factor > 1 and nfft % factor == 0 else nfft
        bins = short // 2 + 1
        f = self.op.f_hz[:bins]
        part = spec[..., :bins]
        if band_hz is not None:
            part = part * band_gain(f, *band_hz)
        out = fft.irfft(advanced(part, f, advance_s), short, axis=-1)
        if short == nfft:
            return out[..., :self.n:factor]
        return out[..., :-(-self.n // factor)] / factor


class _Band:
    """One mode's problem: decimated forcing basis, wheel basis and measured band signal."""

    def __init__(self, spec: _Spectra, band: tuple, size: int, rate_per_edge: float):
        fs = spec.fs
        self.advance = spec.advance
        self.band = tuple(float(b) for b in band)
        self.q, self.p = _factors(fs, band[1], rate_per_edge)
        self.dt = self.q / fs
        out = self.q * self.p
        # anti-aliasing before decimation
        self.forcing = spec.decimated(spec.forcing[:size], self.q, band_hz=(
            (0.0, FORCING_EDGE * band[1]) if self.q > 1 else None))
        self.basis = spec.basis[:size, :, ::out]
        self.target = spec.decimated(spec.contact, out, band_hz=band, advance_s=self.advance)
        # the vehicle's apparent mass in the band: wheel force on deck acceleration, summed
        # over the wheels (kg)
        acc = (self.target if self.advance is None else
               spec.decimated(spec.contact, out, band_hz=band))
        dyn = spec.decimated(spec.force, out, band_hz=band)
        self.apparent_mass_kg = float(np.sum(np.abs(np.sum(dyn * acc, axis=1))
                                             / np.maximum(np.sum(acc * acc, axis=1), 1e-300)))
        self.op = BandOperator(self.target.shape[-1], fs / out, *band)
        self._last_jacobian = (None, None)

    def _response(self, g, omega, zeta):
        """Modal response at the response rate, taken at the output rate."""
        # the optimiser may try any value: keep it to an oscillator (positive frequency,
        # under-critical damping); the fit's optimum lies well inside
        omega, zeta = max(omega, 1e-6), min(max(zeta, -ZETA_LIMIT), ZETA_LIMIT)
        return modal_response(g, omega, zeta, self.dt)[..., ::self.p]

    def predict(self, theta: np.ndarray) -> np.ndarray:
        """Band-limited contact accelerations (2, n) of the mode ``theta``."""
        omega, zeta, c = 2.0 * np.pi * theta[0], theta[1], theta[2:]
        r = self._response(_combine(c, self.forcing), omega, zeta)
        return self.op.accel(_combine(c, self.basis) * r, advance_s=self.advance)

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Jacobian of :meth:`predict` (flattened) by ``theta``: columns f, zeta, c."""
        # the optimiser asks twice at its start and at its last point: the one before serves
        key = np.asarray(theta, dtype=np.float64).tobytes()
        if self._last_jacobian[0] == key:
            return self._last_jacobian[1].copy()
        jac = self._jacobian(theta)
        self._last_jacobian = (key, jac)
        return jac.copy()

    def _jacobian(self, theta):
        omega, zeta, c = 2.0 * np.pi * theta[0], theta[1], theta[2:]
        g = _combine(c, self.forcing)
        r = self._response(g, omega, zeta)
        psi = _combine(c, self.basis)
        dw = _FD_OMEGA * omega
        r_w = (self._response(g, omega + dw, zeta) - r) * (2.0 * np.pi / dw)
        r_z = (self._response(g, omega, zeta + _FD_ZETA) - r) / _FD_ZETA
        resp = self._response(self.forcing, omega, zeta)       # (K, n)
        cols = np.concatenate([np.stack([psi * r_w, psi * r_z]),
                               self.basis * r + psi[None] * resp[:, None]])
        return self.op.accel(cols, advance_s=self.advance).reshape(cols.shape[0], -1).T

    def scan_sums(self, freqs_hz: np.ndarray, coef: np.ndarray) -> tuple:
        """
        Return ``(y.y, y.t, t.t)`` of the undamped mode of shape ``coef`` at each frequency.

        ``y`` the model, ``t`` the measured band signal: the sums that a scan over several
        records adds up before it takes the best scale.
        """
        g = _combine(coef, self.forcing)
        psi = _combine(coef, self.basis)
        target = self.target
        # every trial at once: one batched transform
        y = self.op.accel(np.stack([psi * self._response(g, 2.0 * np.pi * f, 0.0)
                                    for f in freqs_hz]), advance_s=self.advance)
        axes = tuple(range(1, y.ndim))
        return (np.sum(y * y, axis=axes), np.sum(y * target, axis=axes),
                float(np.sum(target * target)))

    def scan(self, freqs_hz: np.ndarray, coef: np.ndarray) -> np.ndarray:
        """Relative residual of the undamped mode of shape ``coef`` at each frequency."""
        yy, yt, norm2 = self.scan_sums(freqs_hz, coef)
        return 1.0 - yt * np.abs(yt) / np.maximum(yy * norm2, 1e-300)

    def reshaped(self, theta: np.ndarray) -> np.ndarray:
        """
        Return ``theta`` with the shape that best fits the wheels given its modal history.

        The deck under the wheels is linear in the shape once the modal coordinate ``r(t)``
        is fixed, so that shape is one linear least-squares solve; it becomes the forcing's
        shape of the next round (the model's version of reading the envelope).
        """
        c = theta[2:]
        d = np.linalg.solve(*self.shape_normal(theta))
        out = theta.copy()
        out[2:] = d * np.sqrt(_norm(c) / max(_norm(d), 1e-300))
        return out

    def shape_normal(self, theta: np.ndarray) -> tuple:
        """
        Return the normal equations ``(A^T A, A^T t)`` of the shape given the modal history.

        ``A`` maps the shape coefficients to the band signal with the modal coordinate of
        ``theta`` fixed (:meth:`reshaped`); records that share the shape add theirs.
        """
        omega, zeta, c = 2.0 * np.pi * theta[0], theta[1], theta[2:]
        r = self._response(_combine(c, self.forcing), omega, zeta)
        cols = self.op.accel(self.basis * r, advance_s=self.advance)
        a = cols.reshape(cols.shape[0], -1).T
        return _gram(a, a), _gram(a, self.target.reshape(-1, 1))[:, 0]

    def without(self, known: Sequence) -> '_Band':
        """
        Return this problem with the response of the modes ``known`` taken from its target.

        ``known``: the ``theta`` of the modes fitted before (their shapes cut or padded with
        zeros to this band's basis). Another mode's forced response to the same wheel
        forces inside this band would otherwise be fitted as part of this mode (module
        notes); the forcing, basis and trust sums are this band's own.
        """
        if not known:
            return self
        size = self.basis.shape[0]
        target = self.target
        for theta in known:
            theta = np.asarray(theta, dtype=np.float64)
            c = np.zeros(size)
            n = min(size, theta.size - 2)
            c[:n] = theta[2:2 + n]
            target = target - self.predict(np.r_[theta[:2], c])
        out = copy.copy(self)
        out.target = target
        return out

    def scaled(self, theta: np.ndarray) -> tuple:
        """Return ``theta`` with the shape scaled to fit best, and the relative residual."""
        y = self.predict(theta)
        gain = float(np.sum(y * self.target) / max(np.sum(y * y), 1e-300))
        out = theta.copy()
        out[2:] *= np.sqrt(abs(gain))
        fit = abs(gain) * y
        return out, _norm(fit - self.target) / _norm(self.target)


def _trust(band: _Band, sol) -> tuple:
    """Residual, condition number and frequency standard error of a solution."""
    jac = np.asarray(sol.jac)
    norms = np.linalg.norm(jac, axis=0)
    scaled = jac / np.where(norms > 0, norms, 1.0)
    eig = np.linalg.eigvalsh(_gram(scaled, scaled))
    cond = float(np.sqrt(eig[-1] / eig[0])) if eig[0] > 0 else np.inf
    dof = max(1, jac.shape[0] - jac.shape[1])
    cov = np.linalg.pinv(_gram(jac, jac)) * (float(np.sum(sol.fun ** 2)) / dof)
    std = float(np.sqrt(max(cov[0, 0], 0.0)))
    resid = _norm(sol.fun) / _norm(band.target)
    return resid, cond, std


def _fit_mode(prob: _Band, mode: int, loaded_hz: float, start_coef: np.ndarray,
              half_width_hz: float, crossing_s: float) -> ModeFit:
    """Scan, reshape and refine one mode (module notes)."""
    step = SCAN_STEP / crossing_s
    half = max(1, int(np.ceil(half_width_hz / step)))
    # every other point of the grid, then the best one's two neighbours
    grid = np.arange(-half, half + 1)
    coarse = grid[grid % 2 == 0]
    cost = prob.scan(loaded_hz + step * coarse, start_coef)
    best = int(coarse[int(np.argmin(cost))])
    near = np.array([i for i in (best - 1, best + 1) if abs(i) <= half])
    cand = np.r_[best, near]
    cost = np.r_[np.min(cost), prob.scan(loaded_hz + step * near, start_coef)]
    f0 = loaded_hz + step * float(cand[int(np.argmin(cost))])
    best = prob.scaled(np.r_[f0, 0.0, start_coef])
    for _ in range(RESHAPE_ROUNDS):
        best = prob.scaled(prob.reshaped(best[0]))

    def residual(theta):
        return (prob.predict(theta) - prob.target).ravel()

    sol = optimize.least_squares(residual, best[0], jac=prob.jacobian, method='lm',
                                 x_scale='jac', ftol=LM_TOL, xtol=LM_TOL)
    resid, cond, std = _trust(prob, sol)
    return ModeFit(mode, float(sol.x[0]), float(loaded_hz), float(sol.x[1]),
                   sol.x[2:].copy(), resid, cond, std, prob.band)


def _checked(rec, loaded_hz, start_shapes, positions_m, search) -> tuple:
    """Return the checked inputs of :func:`fit_modes` and where a wheel is on the deck."""
    f = np.asarray(loaded_hz, dtype=np.float64)
    shapes = np.atleast_2d(np.asarray(start_shapes, dtype=np.float64))
    pos = np.asarray(positions_m, dtype=np.float64)
    if f.size == 0 or not np.all(f > 0) or np.any(np.diff(f) <= 0):
        msg = f'loaded_hz={list(f)} must be positive and ascending'
        raise ConfigError(msg)
    if shapes.shape != (f.size, pos.size):
        msg = f'start_shapes of shape {shapes.shape} must be ({f.size}, {pos.size})'
        raise ConfigError(msg)
    if not 0.0 < search <= 0.5:
        msg = f'search={search} must be in (0, 0.5]'
        raise ConfigError(msg)
    x = np.asarray(rec.chainage_m, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 2:
        msg = f'chainage_m of shape {x.shape} must be (N, 2): front and rear wheel'
        raise ConfigError(msg)
    on = np.any((x >= 0.0) & (x <= float(rec.length_m)), axis=1)
    if on.sum() < 2 or on[0] or on[-1]:
        msg = ('the record must hold the whole crossing: both wheels off the deck at its '
               'start and end')
        raise ConfigError(msg)
    return f, shapes, pos, on


def fit_modes(rec: WheelRecord, loaded_hz: Sequence[float], start_shapes: ArrayLike,
              positions_m: ArrayLike, *, search: float = 0.1,
              modes: Optional[Sequence[int]] = None,
              rate_per_edge: float = RATE_PER_EDGE,
              cancel_road: bool = False, subtract_fitted: bool = True) -> tuple:
    """
    Fit every mode to the two wheels' record (module notes).

    Parameters
    ----------
    rec : WheelRecord
        Forces and contact accelerations of both wheels, their chainages.
    loaded_hz : sequence of float
        Loaded (identified) frequencies, ascending, Hz: the start and the bands.
    start_shapes : array_like (M, P)
        Start shapes (e.g. the envelope estimate) at ``positions_m``, any scale and sign.
    positions_m : array_like (P,)
        Their chainages, m.
    search : float
        Relative half-width of the unloaded frequency's scan around the loaded one.
    modes : sequence of int, optional
        Mode numbers (default 1..M).
    rate_per_edge : float
        Rate of the fit in upper band edges (``inf``: the record's own rate; the cubic
        forcing's error grows as ``(w dt)^4``, ~1e-3 at the default).
    cancel_road : bool
        Fit the front wheel's contact acceleration minus the rear wheel's when it reaches
        the same chainage (``d / v`` later, at the mean speed): the road's profile, the
        same for both wheels, cancels; the bridge's response does not.
    subtract_fitted : bool
        Take the response of the modes fitted before from each later mode's band
        (:meth:`_Band.without`; False: each mode alone).

    Returns
    -------
    tuple of ModeFit

    Raises
    ------
    ConfigError
        For frequencies that are not positive and ascending, shapes that do not match, a
        search outside (0, 0.5], or a record in which the vehicle does not cross the deck.

    """
    f, shapes, pos, on = _checked(rec, loaded_hz, start_shapes, positions_m, search)
    x = np.asarray(rec.chainage_m, dtype=np.float64)
    length = float(rec.length_m)
    crossing_s = on.sum() / float(rec.fs_hz)
    speed = (length + abs(float(np.median(x[:, 0] - x[:, 1])))) / crossing_s
    advance = None
    if cancel_road:
        duration = (x.shape[0] - 1) / float(rec.fs_hz)
        advance = abs(float(np.median(x[:, 0] - x[:, 1]))) * duration / (x[-1, 0] - x[0, 0])
    numbers = list(range(1, f.size + 1)) if modes is None else [int(m) for m in modes]
    bands = band_edges_hz(f)
    sizes = [basis_size(n, fk, b, speed, length) for n, fk, b in zip(numbers, f, bands)]
    # one transform length that every band's decimation divides (unless that pads the
    # record by more than an eighth: then the bands decimate in time)
    multiple = int(np.lcm.reduce([np.prod(_factors(float(rec.fs_hz), b[1], rate_per_edge))
                                  for b in bands]))
    spectra = _Spectra(rec, max(sizes), advance,
                       multiple if multiple <= x.shape[0] // 8 else 1)
    out, coupling = [], None
    for k, (fk, band, size, number) in enumerate(zip(f, bands, sizes, numbers)):
        coef = np.linalg.lstsq(sine_basis(pos, length, size).T, shapes[k], rcond=None)[0]
        known = [np.r_[m.frequency_hz, m.damping_ratio, m.coefficients]
                 for m in out] if subtract_fitted else []
        prob = _Band(spectra, band, size, rate_per_edge).without(known)
        half = search * fk
        if coupling is not None:
            half = min(half, fk * SHIFT_SAFETY * coupling * prob.apparent_mass_kg
                       + (number / 2.0 + 2.0) / crossing_s)
        fit = _fit_mode(prob, number, float(fk), coef, half, crossing_s)
        if coupling is None:
            coupling = abs(fk / fit.frequency_hz - 1.0) / max(prob.apparent_mass_kg, 1e-300)
        out.append(fit)
    return tuple(out)


def shape_at(fit: ModeFit, positions_m: ArrayLike, length_m: float) -> np.ndarray:
    """Return ``psi`` of ``fit`` at ``positions_m`` (kg^-1/2)."""
    return sine_basis(positions_m, length_m, len(fit.coefficients)).T @ fit.coefficients
