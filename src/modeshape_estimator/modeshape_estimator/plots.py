"""
PNG plots of an estimation result (matplotlib Agg canvas; no display, no pyplot state).

* ``plot_shapes(result, path)`` - ``shapes.png``: one panel per mode, the estimated signed
  shape (markers at the grid) against the reference shape when the result carries one,
  chainage in m on x, normalised shape on y; title with frequency and MAC.
* ``plot_spectrum(result, path, spectrum=None)`` - ``spectrum.png``: amplitude spectrum of
  the bridge part (log scale, m/s^2 over Hz) with the picked bridge frequencies, their pass
  bands and the vehicle frequency marked. Uses ``result.spectrum`` (kept in memory by
  ``estimate``) unless ``spectrum`` is given; a result read back from JSON has none, and
  then only the marks are drawn.

Both return the path written.
"""
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

__all__ = ['plot_shapes', 'plot_spectrum']


def plot_shapes(result, path):
    """Write ``shapes.png``: estimated vs reference shape per mode."""
    path = Path(path)
    n = max(len(result.modes), 1)
    fig = Figure(figsize=(7.0, 2.4 * n + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, squeeze=False)
    for ax, m in zip(axes[:, 0], result.modes):
        x = np.asarray(m.positions_m, dtype=float)
        ax.axhline(0.0, color='0.7', lw=0.8)
        if m.reference_shape is not None:
            ax.plot(x, m.reference_shape, '-', color='0.3', lw=1.5, label='reference')
        ax.plot(x, m.shape, 'o-', color='C0', ms=4, lw=1.0, label='estimated')
        title = f'mode {m.mode}: {m.frequency_hz:.4g} Hz'
        if m.paper_mac is not None:
            title += f', MAC {m.mac:.4f} (paper Eq. 39: {m.paper_mac:.4f})'
        ax.set_title(title, fontsize=9)
        ax.set_ylabel('shape (-)')
        ax.set_ylim(-1.15, 1.15)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc='lower left')
    axes[-1, 0].set_xlabel('chainage x (m)')
    p = result.passage
    fig.suptitle(f'passage {p.id}: {p.speed_mean_m_s or float("nan"):.3g} m/s over '
                 f'{p.bridge_length_m:g} m', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def plot_spectrum(result, path, spectrum=None):
    """Write ``spectrum.png``: spectrum of the bridge part with the picked peaks."""
    path = Path(path)
    spec = spectrum if spectrum is not None else result.spectrum
    fig = Figure(figsize=(7.5, 3.8))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    f_top = max([m.band_hz[1] if m.band_hz else m.frequency_hz for m in result.modes]
                + [result.vehicle_frequency_hz or 0.0] + [1.0]) * 1.3
    if spec is not None:
        sel = (spec.freq_hz > 0) & (spec.freq_hz <= f_top)
        ax.semilogy(spec.freq_hz[sel], np.maximum(spec.amplitude[sel], 1e-300), color='C0',
                    lw=0.8, label='bridge part (Hann)')
        lo = max(float(np.min(spec.amplitude[sel][spec.amplitude[sel] > 0]))
                 if np.any(spec.amplitude[sel] > 0) else 1e-12, 1e-300)
        ax.set_ylim(bottom=max(lo, float(np.max(spec.amplitude[sel])) * 1e-10))
    else:
        ax.set_yscale('log')
    for m in result.modes:
        ax.axvline(m.frequency_hz, color='C3', lw=1.0, ls='--')
        if m.band_hz:
            ax.axvspan(m.band_hz[0], m.band_hz[1], color='C3', alpha=0.12)
        ax.annotate(f'{m.mode}: {m.frequency_hz:.4g} Hz', (m.frequency_hz, 1.0),
                    xycoords=('data', 'axes fraction'), xytext=(3, -12),
                    textcoords='offset points', fontsize=8, color='C3')
    if result.vehicle_frequency_hz:
        ax.axvline(result.vehicle_frequency_hz, color='C2', lw=1.0, ls=':',
                   label=f'vehicle {result.vehicle_frequency_hz:.4g} Hz '
                         f'({result.vehicle_frequency_source})')
    ax.set_xlim(0.0, f_top)
    ax.set_xlabel('frequency (Hz)')
    ax.set_ylabel('amplitude (m/s$^2$)')
    ax.set_title(f'passage {result.passage.id}: picked bridge frequencies (dashed, pass '
                 f'bands shaded)', fontsize=9)
    ax.grid(True, which='both', alpha=0.25)
    ax.legend(fontsize=8, loc='lower left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
