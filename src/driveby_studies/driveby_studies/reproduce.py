"""
Reproduce the seed paper's four case studies offline (``make reproduce``).

Yang, Li & Chang, "Constructing the mode shapes of a bridge from a passing vehicle: a
theoretical study", Sec. 5: the 30 m simply supported bridge and the 1000 kg / 170 kN/m
sprung mass, ideal accelerometer, estimated with the paper's method (band-pass + Hilbert
envelope) as implemented in ``modeshape_estimator``. Prints our numbers side by side with
the paper's and writes the counterparts of the paper's Figs. 5-12 as PNGs.

    ros2 run driveby_studies reproduce --out out/reproduce

Cases: 5.1 smooth road at 2 m/s (frequencies, Figs. 5-8); 5.2 speeds 2, 4, 8 m/s (Table 1,
Fig. 9); 5.3 random traffic of Table 2 (Fig. 10); 5.4 ISO 8608 class A roughness (Figs.
11-12). Then the studies beyond the paper (:mod:`.methods_study`, and the multi-passage
study of ``driveby_studies.multipass_study`` where it is installed, and the "real vehicles"
table of ``driveby_studies.vehicles_reproduce``), their cases as Dask
tasks on a local cluster (``--workers``, one process per core by default) or an existing
one (``--scheduler``).
"""
import argparse
import importlib
import os
from pathlib import Path
import sys
import time
from typing import Any, Optional, Sequence

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_common.engine import dask_client, EngineError
from modeshape_estimator.envelope import band_component, PassBand
from modeshape_estimator.identification import amplitude_spectrum
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference
import numpy as np

from .figures import new_figure, save_figure, shape_figure

PAPER_FREQUENCIES_HZ = (3.87, 15.27, 34.40)
PAPER_TABLE_1 = {2.0: (0.9984, 0.9999, 0.9981), 4.0: (0.9998, 0.9955, 0.8858),
                 8.0: (0.9997, 0.9790, 0.6824)}
PAPER_TRAFFIC = (0.9990, 0.999, 0.9994)
PAPER_ROUGH_A = (0.9980, 0.9858, 0.7957)
SPEED_SCENARIOS = {2.0: 'paper_2ms', 4.0: 'paper_4ms', 8.0: 'paper_8ms'}


class Case:
    """One simulated passage of a scenario and its estimate (ideal accelerometer)."""

    def __init__(self, name: str, *, config: Optional[EstimatorConfig] = None, **overrides):
        self.scenario = load_scenario(name, **overrides)
        self.sim = simulate(self.scenario)
        t_ns = self.sim.t_ns
        self.force = self.sim.specific_force_m_s2
        passages = extract_passages(t_ns, self.force, t_ns, self.sim.chainage_m[:, 0],
                                    self.sim.speed_m_s,
                                    bridge_length_m=self.scenario.bridge.length_m,
                                    source=name)
        complete = [p for p in passages if p.ok]
        if not complete:
            msg = f'{name}: no complete passage ({[p.reason for p in passages]})'
            raise SystemExit(msg)
        self.passage = complete[0]
        self.reference = fe_reference(self.scenario, 3)
        self.config = config or EstimatorConfig(bridge_length_m=self.scenario.bridge.length_m)
        self.error = None
        try:
            self.result = estimate(self.passage, self.config, self.reference)
        except Exception as exc:  # noqa: B902 - reported in the table, not hidden
            self.result, self.error = None, f'{type(exc).__name__}: {exc}'

    def paper_macs(self) -> list:
        """Paper Eq. 39 measure per mode (nan where not identified)."""
        if self.result is None:
            return [float('nan')] * 3
        by_mode = {m.mode: m.paper_mac for m in self.result.modes}
        return [by_mode.get(n, float('nan')) for n in (1, 2, 3)]

    def bridge_part(self) -> tuple:
        """Time (s) and acceleration (gravity and mean removed) between entry and exit."""
        p = self.passage
        sl = slice(p.entry_index, p.exit_index)
        t = np.arange(p.accel_m_s2.size) / p.fs_hz
        return t[sl] - t[p.entry_index], p.accel_m_s2[sl]


def _row(label, ours, paper):
    cells = ' '.join(f'{o:10.6f} ({q:.4f})' for o, q in zip(ours, paper))
    return f'  {label:<22}{cells}'


def case_smooth(out: Path) -> 'Case':
    """Sec. 5.1: frequencies and Figs. 5-8 at 2 m/s."""
    print('\n== Case 5.1: smooth road, 2 m/s (ideal accelerometer) ==')
    c = Case('paper_2ms')
    r = c.result
    fe = [c.reference.frequency_hz(n) for n in (1, 2, 3)]
    print(f'  {"mode":<6}{"ours Hz":>10}{"FE Hz":>10}{"paper Hz":>10}')
    for m, f_fe, f_p in zip(r.modes, fe, PAPER_FREQUENCIES_HZ):
        print(f'  {m.mode:<6}{m.frequency_hz:>10.2f}{f_fe:>10.2f}{f_p:>10.2f}')
    print(f'  vehicle frequency identified: {r.vehicle_frequency_hz:.3f} Hz '
          f'(sqrt(k/m)/2pi = {np.sqrt(170e3 / 1000) / 2 / np.pi:.3f} Hz)')

    t, a = c.bridge_part()
    fig, ax = new_figure(1, height_per_row=2.8)
    ax[0, 0].plot(t, a, lw=0.6)
    ax[0, 0].set_xlabel('time since entry (s)')
    ax[0, 0].set_ylabel('vehicle acceleration (m/s$^2$)')
    ax[0, 0].set_title('Fig. 5: acceleration response of the test vehicle (2 m/s)')
    save_figure(fig, out, 'fig05_vehicle_response.png')

    spec = amplitude_spectrum(a, c.passage.fs_hz)
    fig, ax = new_figure(1, height_per_row=2.8)
    sel = (spec.freq_hz > 0) & (spec.freq_hz < 45)
    ax[0, 0].semilogy(spec.freq_hz[sel], spec.amplitude[sel], lw=0.7)
    for m in r.modes:
        ax[0, 0].axvline(m.frequency_hz, color='C3', ls='--', lw=0.8)
        ax[0, 0].annotate(f'{m.frequency_hz:.2f} Hz', (m.frequency_hz, 0.9),
                          xycoords=('data', 'axes fraction'), fontsize=8, color='C3')
    ax[0, 0].set_xlabel('frequency (Hz)')
    ax[0, 0].set_ylabel('amplitude (m/s$^2$)')
    ax[0, 0].set_title('Fig. 6: acceleration spectrum of the test vehicle')
    save_figure(fig, out, 'fig06_spectrum.png')

    fig, ax = new_figure(3)
    full_t = np.arange(c.passage.accel_m_s2.size) / c.passage.fs_hz
    full_t = full_t - full_t[c.passage.entry_index]
    sl = slice(c.passage.entry_index, c.passage.exit_index)
    for k, m in enumerate(r.modes):
        band = _band(m)
        y, _, _ = band_component(c.passage.accel_m_s2, c.passage.fs_hz, band)
        ax[k, 0].plot(full_t[sl], y[sl], lw=0.5)
        ax[k, 0].set_ylabel(f'mode {m.mode} (m/s$^2$)')
        ax[k, 0].set_title(f'({"abc"[k]}) component at {m.frequency_hz:.2f} Hz, band '
                           f'{band.lo_hz:.2f}-{band.hi_hz:.2f} Hz', fontsize=9)
    ax[-1, 0].set_xlabel('time since entry (s)')
    fig.suptitle('Fig. 7: component responses of the bridge frequencies', fontsize=10)
    save_figure(fig, out, 'fig07_components.png')

    shape_figure(out, 'fig08_shapes_2ms.png',
                 'Fig. 8: mode shapes, present approach vs theory (2 m/s)', [('2 m/s', c)])
    return c


def _band(mode_result):
    lo, hi = mode_result.band_hz
    return PassBand(lo, hi, 0.5 * (hi - lo), 0.5 * (hi - lo), '')


def case_speeds(out: Path, first: Case) -> None:
    """Sec. 5.2: Table 1 and Fig. 9."""
    print('\n== Case 5.2: vehicle speed, Table 1 (Eq. 39 measure; paper in brackets) ==')
    print(f'  {"speed":<22}{"mode 1":>18}{"mode 2":>18}{"mode 3":>18}')
    cases = []
    for speed, name in SPEED_SCENARIOS.items():
        c = first if speed == 2.0 else Case(name)
        cases.append((f'{speed:g} m/s', c))
        print(_row(f'{speed:g} m/s', c.paper_macs(), PAPER_TABLE_1[speed]))
    shape_figure(out, 'fig09_shapes_speeds.png',
                 'Fig. 9: mode shapes for vehicle speeds 2, 4 and 8 m/s', cases)


def case_traffic(out: Path) -> None:
    """Sec. 5.3: random traffic of Table 2 and Fig. 10."""
    print('\n== Case 5.3: random traffic (Table 2), 2 m/s ==')
    c = Case('paper_traffic')
    speeds = ', '.join(f'{v:.2f}' for v in np.atleast_1d(c.sim.traffic_speed_m_s))
    print(f'  accompanying vehicles at 1, 3, 5 m, speeds drawn: {speeds} m/s')
    if c.error:
        print(f'  estimate failed: {c.error}')
    print(_row('traffic', c.paper_macs(), PAPER_TRAFFIC))
    for w in (c.result.warnings if c.result else ()):
        print(f'  warning: {w}')
    shape_figure(out, 'fig10_shapes_traffic.png',
                 'Fig. 10: mode shapes with random traffic', [('traffic', c)])


def case_roughness(out: Path, smooth: Case) -> None:
    """Sec. 5.4: class A roughness, Figs. 11-12."""
    print('\n== Case 5.4: ISO 8608 class A roughness, 2 m/s ==')
    c = Case('paper_rough_a')
    if c.error:
        # the automatic peak picking may not find the bridge above the road response; use
        # the frequencies of the smooth-road passage as search bands (+/- 10 %)
        bands = []
        for m in smooth.result.modes:
            bands += [0.9 * m.frequency_hz, 1.1 * m.frequency_hz]
        print(f'  automatic identification failed ({c.error}); searching +/-10 % around '
              'the smooth-road frequencies')
        c = Case('paper_rough_a', config=EstimatorConfig(search_bands_hz=tuple(bands)))
    print(_row('class A', c.paper_macs(), PAPER_ROUGH_A))

    rough = c.sim.road_m[:, 0]
    x = c.sim.chainage_m[:, 0]
    on = (x >= 0) & (x <= c.scenario.bridge.length_m)
    fig, ax = new_figure(2)
    ax[0, 0].plot(x[on], rough[on] * 1e3, lw=0.6)
    ax[0, 0].set_title('(a) full span', fontsize=9)
    close = (x >= 15) & (x <= 16)
    ax[1, 0].plot(x[close], rough[close] * 1e3, lw=0.8)
    ax[1, 0].set_title('(b) close-up 15-16 m', fontsize=9)
    for a in ax[:, 0]:
        a.set_ylabel('elevation (mm)')
    ax[-1, 0].set_xlabel('chainage x (m)')
    fig.suptitle('Fig. 11: road surface roughness profile (ISO 8608 class A)', fontsize=10)
    save_figure(fig, out, 'fig11_roughness.png')
    shape_figure(out, 'fig12_shapes_rough.png',
                 'Fig. 12: mode shapes on a rough road (class A)', [('class A', c)])


#: The studies beyond the paper: (module, function of ``out``), run where installed
STUDIES = (('driveby_studies.methods_study', 'reproduce_studies'),
           ('driveby_studies.multipass_study', 'reproduce_studies'),
           ('driveby_studies.vehicles_reproduce', 'reproduce_studies'))


def beyond_the_paper(out: Path, *, client: Any = None) -> None:
    """
    Run the studies beyond the paper (:data:`STUDIES`) whose modules are installed.

    Their cases are Dask tasks on ``client`` (None: run here, one after the other).
    """
    for module, func in STUDIES:
        try:
            mod = importlib.import_module(module)
        except ImportError:
            print(f'  {module}: not installed, skipped', flush=True)
            continue
        t0 = time.monotonic()
        getattr(mod, func)(out, client=client)
        print(f'  {module}: {time.monotonic() - t0:.0f} s', flush=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the four cases; exit 0 when every case ran."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', default='out/reproduce', help='folder for the PNGs')
    ap.add_argument('--paper-only', action='store_true',
                    help="only the paper's four cases, not the studies beyond it")
    where = ap.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, default=os.cpu_count() or 1, metavar='N',
                       help='run the studies beyond the paper as Dask tasks on a local '
                       'cluster of N worker processes (default: one per core; 1: here, '
                       'one after the other)')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='run them on the Dask cluster at ADDRESS (tcp://host:8786)')
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error(f'--workers={args.workers} must be >= 1 (worker processes)')
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    smooth = case_smooth(out)
    case_speeds(out, smooth)
    case_traffic(out)
    case_roughness(out, smooth)
    if not args.paper_only:
        workers = args.workers if args.workers > 1 and args.scheduler is None else None
        try:
            with dask_client(workers=workers, scheduler=args.scheduler) as client:
                beyond_the_paper(out, client=client)
        except EngineError as exc:
            print(f'reproduce: error: {exc}', file=sys.stderr)
            return 2
    print(f'\nreproduce: done in {time.monotonic() - t0:.0f} s; figures in {out}/')
    return 0


if __name__ == '__main__':
    sys.exit(main())
