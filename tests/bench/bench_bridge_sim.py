"""Benchmark of the bridge_sim physics core (``make bench``; prints figures, asserts nothing).

- One paper-case passage (2 m/s over the 30 m bridge, 15,001 steps of 1 ms = 15 s of
  bridge time) as a multiple of real time, best of several runs after a warm-up
  (numba compile/cache load excluded and reported separately).
- The dense-solve reference on the same passage (assembled coupled matrices, one
  ``numpy.linalg.solve`` per step) and the speed-up of the fast path over it.
- Cost per step against element count (20, 80, 320 elements): should grow linearly.
- The heavy two-axle truck (``truck``, 12 t, 2 m/s) against the paper's sprung mass on
  the same bridge and run length, side by side in one run, and their ratio (goal: the
  truck at least 0.5x the sprung mass's speed).
- Traffic (paper Table 2), class A roughness, ambient and Poisson-traffic (damped bridge,
  30 s spin-up) runs, and peak memory of a passage.
"""
import sys
import time
import tracemalloc


def _best(fn, repeat):
    best = float('inf')
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    """Run the benchmark and print the figures."""
    import numpy as np

    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate

    paper = load_scenario('paper_2ms', approach_m=0.0, exit_m=0.0)
    t0 = time.perf_counter()
    res = simulate(paper)
    first = time.perf_counter() - t0
    steps = res.time_s.size
    bridge_time = res.time_s[-1]
    fast = _best(lambda: simulate(paper), 7)
    print(f'paper_2ms passage: {steps} steps, {bridge_time:.1f} s bridge time')
    print(f'  first call (numba cache load / compile): {first * 1e3:8.1f} ms')
    print(f'  fast path   : {fast * 1e3:8.2f} ms  = {bridge_time / fast:8.0f} x real time '
          f'({fast / steps * 1e9:.0f} ns/step)  goal >= 1000 x')

    short = load_scenario('paper_2ms', approach_m=0.0, exit_m=0.0, speed_m_s=20.0)
    n_short = simulate(short).time_s.size
    dense = _best(lambda: simulate(short, reference=True), 1) * (steps / n_short)
    print(f'  dense solve : {dense * 1e3:8.0f} ms  = {bridge_time / dense:8.1f} x real time '
          f'(timed on {n_short} steps, scaled)')
    print(f'  speed-up fast / dense: {dense / fast:.0f} x')

    truck = load_scenario('truck', approach_m=0.0, exit_m=0.0)
    simulate(truck)
    n_truck = simulate(truck).time_s.size
    t_paper = _best(lambda: simulate(paper), 7) / steps
    t_truck = _best(lambda: simulate(truck), 7) / n_truck
    print('truck (two-axle, 4 DOFs, 2 contacts, 4 sensors) vs paper sprung mass, per step:')
    print(f'  paper_2ms: {t_paper * 1e9:7.0f} ns/step   truck: {t_truck * 1e9:7.0f} ns/step   '
          f'speed ratio truck / paper = {t_paper / t_truck:.2f}  goal >= 0.5')

    print('cost against element count (paper passage, 15,001 steps):')
    base = None
    for n_el in (20, 80, 320):
        sc = paper.with_overrides(n_elements=n_el)
        simulate(sc)
        t = _best(lambda: simulate(sc), 3)
        base = base or t / n_el
        print(f'  {n_el:4d} elements: {t * 1e3:8.2f} ms  {bridge_time / t:8.0f} x real time  '
              f'{t / steps * 1e9:7.0f} ns/step  (time / elements relative to 20: '
              f'{t / n_el / base:.2f})')

    for name in ('paper_traffic', 'paper_rough_a', 'paper_ambient', 'two_span',
                 'paper_damped_traffic', 'truck_rough_b', 'van_joints'):
        sc = load_scenario(name)
        simulate(sc)
        t = _best(lambda: simulate(sc), 3)
        r = simulate(sc)
        print(f'{name:14s}: {r.time_s.size} steps, {t * 1e3:7.2f} ms, '
              f'{r.time_s[-1] / t:6.0f} x real time'
              + (f' (incl. {sc.traffic_stream.spinup_s:g} s spin-up, '
                 f'{r.traffic_speed_m_s.size} stream vehicles)'
                 if sc.traffic_stream.enabled else ''))

    tracemalloc.start()
    simulate(paper)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out_bytes = sum(np.asarray(getattr(res, k)).nbytes for k in (
        'time_s', 'chainage_m', 'speed_m_s', 'body_disp_m', 'body_vel_m_s', 'body_acc_m_s2',
        'contact_disp_m', 'contact_force_n', 'road_m'))
    print(f'peak traced memory of a paper passage: {peak / 1e6:.1f} MB '
          f'(result arrays {out_bytes / 1e6:.1f} MB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
