"""
Benchmark of the estimator core (``make bench``; prints figures and ratios, asserts nothing).

- ``estimate`` on one 15,001-sample passage (paper case, 2 m/s over 30 m at 1 kHz, 2.5 s
  margins each side, 3 modes), best and median of several runs, against the 50 ms goal;
  wall-clock and the process's CPU time (the latter does not count other jobs' load).
- "Exit event to result" as the node sees it: the simulated drive streamed through a
  ``PassageBuffer`` in 10 ms chunks; the time of the call that completes the passage plus
  ``estimate`` on it.
- The same passage with ``end_mirror`` off and with a constant carrier (what the options
  cost).
- The paper's Table 2 traffic passage (``paper_traffic``, seed 0), where the step fit
  (``amplitude_steps``, default) runs, against the envelope alone and against the paper
  passage (ratio), and the exit-to-result time of the traffic passage against the 50 ms goal.
- The step fit's inner refinement is a numba kernel (``steps.kernel.refine_kernel``): the
  first traffic estimate of the process (numba compile, or load from its disk cache) is
  timed apart and kept out of the medians; the same passage with the numpy path of the same
  iteration (``steps.model.COMPILED`` off) beside it.
- "before": the same traffic passages with the step fit of commit ``BEFORE_COMMIT`` (its
  ``steps`` package read with ``git show`` into a temporary package, used by this benchmark
  only, behind today's ``events`` front door), its cost and its ratio to the paper passage
  measured in the same run, beside today's and the goal (traffic passage at most
  ``TRAFFIC_GOAL`` times the paper passage); skipped when git or the commit is not there.
"""
import sys
import time

import numpy as np

GOAL_S = 0.050
#: the traffic passage (step fit) at most this many times the paper passage
TRAFFIC_GOAL = 3.0
#: the commit whose step fit (the ``steps`` package) is timed as "before": the search with
#: three screening iterations of every start on the path and two starts refined
BEFORE_COMMIT = 'bee0b5816d406a6cc49ff8bdf2f585531732d49a'
_STEPS = 'src/modeshape_estimator/modeshape_estimator/steps'


def _before_events(tmp):
    """
    Today's ``events`` front door with the step fit of ``BEFORE_COMMIT``, or None.

    The commit's ``steps`` package is written into the directory ``tmp`` (kept until the
    benchmark ends: numba compiles from it) and imported as a subpackage of
    ``modeshape_estimator`` (its relative imports resolve), never written into it.
    """
    import importlib
    import importlib.util
    import os
    import subprocess
    import types

    import modeshape_estimator
    from modeshape_estimator import events
    root = os.path.dirname(os.path.abspath(__file__))
    pkg = os.path.join(tmp, 'steps')
    os.makedirs(pkg, exist_ok=True)
    try:
        for name in ('__init__.py', 'kernel.py', 'model.py', 'search.py'):
            src = subprocess.run(['git', 'show', f'{BEFORE_COMMIT}:{_STEPS}/{name}'], cwd=root,
                                 capture_output=True, text=True, check=True).stdout
            with open(os.path.join(pkg, name), 'w') as fh:
                fh.write(src)
    except (OSError, subprocess.CalledProcessError):
        return None
    name = f'{modeshape_estimator.__name__}._bench_steps_before'
    spec = importlib.util.spec_from_file_location(name, os.path.join(pkg, '__init__.py'),
                                                  submodule_search_locations=[pkg])
    package = importlib.util.module_from_spec(spec)
    sys.modules[name] = package
    spec.loader.exec_module(package)
    front = types.ModuleType(f'{events.__name__}_before')
    front.__dict__.update(vars(events))
    front.fit_steps = importlib.import_module(f'{name}.search').fit_steps
    return front


def _times(fn, repeat, clock=time.perf_counter):
    out = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        out.append(clock() - t0)
    return sorted(out)


def _swapped(module, name, value, fn):
    """CPU times (sorted, 3 runs) of ``fn`` with ``module.name`` set to ``value`` meanwhile."""
    saved = getattr(module, name)
    setattr(module, name, value)
    try:
        return _times(fn, 3, time.process_time)
    finally:
        setattr(module, name, saved)


def _side_by_side(old, paper, cfg, seeds=range(6), repeat=3):
    """
    Traffic passages (seeds 0-5) now and with the step fit ``old``, against ``paper``.

    The three estimates run in turn, ``repeat`` rounds, and each keeps its least CPU time:
    on a loaded machine the load drifts between runs made one after the other.
    """
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    from modeshape_estimator import step_shapes
    from modeshape_estimator.passage import extract_passages
    from modeshape_estimator.pipeline import estimate
    new = step_shapes.ev
    rows = []
    for seed in seeds:
        sim = simulate(load_scenario('paper_traffic', seed=seed))
        t_ns = np.round(sim.time_s * 1e9).astype(np.int64)
        (pt,) = extract_passages(t_ns, sim.body_acc_m_s2[:, 0] + sim.gravity_m_s2, t_ns,
                                 sim.chainage_m[:, 0], sim.speed_m_s, bridge_length_m=30.0)
        best = {'paper': np.inf, 'now': np.inf, 'before': np.inf}
        for _ in range(repeat):
            for key, mod, passage in (('paper', new, paper), ('now', new, pt),
                                      ('before', old, pt)):
                step_shapes.ev = mod
                try:
                    t = _times(lambda: estimate(passage, cfg, None), 1, time.process_time)[0]
                finally:
                    step_shapes.ev = new
                best[key] = min(best[key], t)
        rows.append(best)
        print(f'  seed {seed}: paper passage {best["paper"] * 1e3:6.1f} ms   traffic now '
              f'{best["now"] * 1e3:6.1f} ms ({best["now"] / best["paper"]:.1f}x)   before '
              f'{best["before"] * 1e3:6.1f} ms ({best["before"] / best["paper"]:.1f}x)')
    now = np.median([r['now'] / r['paper'] for r in rows])
    before = np.median([r['before'] / r['paper'] for r in rows])
    print(f'  traffic / paper passage, median over seeds (CPU, least of {repeat} rounds '
          f'each, side by side): now {now:.2f}x, before ({BEFORE_COMMIT[:7]}) {before:.2f}x, '
          f'traffic passage {before / now:.2f}x cheaper; goal <= {TRAFFIC_GOAL:g}x: '
          f'{"met" if now <= TRAFFIC_GOAL else "NOT met"}')


def main():
    """Run the benchmark and print the figures."""
    import numpy as np

    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    from modeshape_estimator.passage import extract_passages, PassageBuffer
    from modeshape_estimator.pipeline import estimate, EstimatorConfig

    sim = simulate(load_scenario('paper_2ms'))
    t_ns = np.round(sim.time_s * 1e9).astype(np.int64)
    f = sim.body_acc_m_s2[:, 0] + sim.gravity_m_s2
    x = sim.chainage_m[:, 0]
    (p,) = extract_passages(t_ns, f, t_ns, x, sim.speed_m_s, bridge_length_m=30.0)
    cfg = EstimatorConfig()
    estimate(p, cfg)                      # warm-up (imports, caches)
    ts = _times(lambda: estimate(p, cfg), 15)
    best, med = ts[0], ts[len(ts) // 2]
    cpu = _times(lambda: estimate(p, cfg), 15, time.process_time)
    print(f'estimate: passage of {p.samples} samples on the bridge '
          f'({p.accel_m_s2.size} with margins), {len(estimate(p, cfg).modes)} modes')
    print(f'  best {best * 1e3:7.2f} ms   median {med * 1e3:7.2f} ms   goal <= 50 ms   '
          f'ratio best/goal {best / GOAL_S:.2f}  median/goal {med / GOAL_S:.2f}')
    print(f'  CPU time of the process (insensitive to other load on the 2 cores): best '
          f'{cpu[0] * 1e3:7.2f} ms   median {cpu[len(cpu) // 2] * 1e3:7.2f} ms   ratio '
          f'median/goal {cpu[len(cpu) // 2] / GOAL_S:.2f}')

    def stream():
        # the drive ends 2.5 s after exit, before the 7.5 s exit margin is covered: the
        # passage completes at finish() (the node calls it when the IMU goes quiet)
        buf = PassageBuffer(bridge_length_m=30.0, config=cfg.passage)
        step = 10
        for i in range(0, t_ns.size, step):
            sl = slice(i, i + step)
            t0 = time.perf_counter()
            done = buf.add_odom(t_ns[sl], x[sl], sim.speed_m_s[sl])
            done += buf.add_imu(t_ns[sl], f[sl])
            if done:
                break
        else:
            t0 = time.perf_counter()
            done = buf.finish()
        estimate(done[0], cfg)
        return time.perf_counter() - t0

    ts = sorted(stream() for _ in range(5))
    print(f'exit event to result (streamed in 10 ms chunks, cut + estimate): '
          f'best {ts[0] * 1e3:7.2f} ms   median {ts[2] * 1e3:7.2f} ms   '
          f'ratio median/goal {ts[2] / GOAL_S:.2f}')
    for label, c in (('end_mirror off', EstimatorConfig(end_mirror=False)),
                     ('constant carrier', EstimatorConfig(max_frequency_shift=0.0))):
        t = _times(lambda: estimate(p, c), 7)
        print(f'  {label:17s}: best {t[0] * 1e3:7.2f} ms   median {t[3] * 1e3:7.2f} ms')
    sim = simulate(load_scenario('paper_traffic'))
    t_ns = np.round(sim.time_s * 1e9).astype(np.int64)
    (pt,) = extract_passages(t_ns, sim.body_acc_m_s2[:, 0] + sim.gravity_m_s2, t_ns,
                             sim.chainage_m[:, 0], sim.speed_m_s, bridge_length_m=30.0)
    plain = EstimatorConfig(amplitude_steps=False)
    tp = _times(lambda: estimate(pt, plain, None), 5, time.process_time)
    # warm-up: the first step fit compiles the numba kernel (or loads it from the cache)
    first = _times(lambda: estimate(pt, cfg, None), 1)[0]
    ts = _times(lambda: estimate(pt, cfg, None), 5, time.process_time)
    paper_cpu = cpu[len(cpu) // 2]
    print(f'paper_traffic (seed 0), CPU: envelope alone median {tp[2] * 1e3:7.1f} ms; with the '
          f'step fit median {ts[2] * 1e3:7.1f} ms (ratio to the envelope alone '
          f'{ts[2] / tp[2]:.1f}x, to the paper passage {ts[2] / paper_cpu:.1f}x, to the 50 ms '
          f'goal {ts[2] / GOAL_S:.1f}x); goal <= {TRAFFIC_GOAL:g}x the paper passage: '
          f'{"met" if ts[2] / paper_cpu <= TRAFFIC_GOAL else "NOT met"}')
    te = _times(lambda: estimate(pt, cfg, None), 3)
    print(f'  traffic passage, estimate (wall; the cut adds < 1 ms): median '
          f'{te[1] * 1e3:7.1f} ms   ratio median/goal {te[1] / GOAL_S:.1f}')
    print(f'  first traffic estimate of the process (wall, numba compile or cache load): '
          f'{first * 1e3:7.1f} ms, {(first - te[1]) * 1e3:7.1f} ms over the median')
    from modeshape_estimator import events
    cols = []
    real = events.fit_steps

    def counted(*a, **k):
        out = real(*a, **k)
        cols.append(sum(m.g_columns for m, _ in out[1]))
        return out

    events.fit_steps = counted
    try:
        estimate(pt, cfg, None)
    finally:
        events.fit_steps = real
    print(f'  work of the step fit: {cols[0]} baseband columns through the band-pass G (a '
          f'forward and an inverse FFT each; independent of the machine and its load)')
    from modeshape_estimator.steps import model
    tn = _swapped(model, 'COMPILED', False, lambda: estimate(pt, cfg, None))
    print(f'  numpy path of the same step fit (steps.model.COMPILED off): median '
          f'{tn[1] * 1e3:7.1f} ms CPU   speed-up of the kernel {tn[1] / ts[2]:.2f}x')
    import tempfile
    with tempfile.TemporaryDirectory(prefix='bench_steps_before_') as tmp:
        old = _before_events(tmp)
        if old is None:
            print('  before: git or commit not available, not timed')
            return 0
        from modeshape_estimator import step_shapes
        step_shapes.ev = old
        try:
            estimate(pt, cfg, None)         # the commit's kernel compiles here, untimed
        finally:
            step_shapes.ev = events
        _side_by_side(old, p, cfg)
    return 0


if __name__ == '__main__':
    sys.exit(main())
