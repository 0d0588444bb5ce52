"""Time the model-based two-axle estimate of one passage against the single-sensor estimate.

Cases: the 12 t truck and the 2.3 t van on the paper's bridge, smooth road, 2 and 8 m/s,
ideal sensors, one passage each (the records as ``simulate`` writes them: 5 m approach and
exit). Per case, ``estimate_two_axle(..., method='model')`` (contact reconstruction,
identification of the loaded frequencies, the fit of modes 1-3) and today's single-sensor
estimate of the same passage, ``pipeline.estimate(passage, EstimatorConfig())`` on the body
sensor above the front axle, are timed alternately in one run, ``REPEATS`` pairs after one
warm-up call each. The medians of both times and the median of the pairs' ratios (a load
that changes during the run then moves both members of a pair) are printed against the goal
(``GOAL_RATIO``), and a last line says whether every case meets it. The machine has 2 cores
shared with other work: read ratios, not digits.
"""
import time

import numpy as np

GOAL_RATIO = 3.0
REPEATS = 9
CASES = ('truck', 'truck_8ms', 'van', 'van_8ms')


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main():
    """Print per case the two medians and their ratio; 0 = ran."""
    from bridge_sim.simulation import simulate
    from driveby_studies.drives import fe_modes, simulated_passage
    from modeshape_estimator.pipeline import estimate, EstimatorConfig
    from modeshape_estimator.vehicles import estimate_two_axle, streams_from_simulation
    pos = np.linspace(0.0, 30.0, 21)
    ratios = []
    print(f'{"case":>10}  {"single s":>9}  {"model s":>8}  {"ratio":>6}  goal <= {GOAL_RATIO:g}')
    for name in CASES:
        sim = simulate(name)
        freqs, _ = fe_modes(sim.scenario, 3, pos)
        streams = streams_from_simulation(sim)
        passage = simulated_passage(sim, accel_m_s2=streams.body_accel_m_s2[:, 0])

        def single():
            estimate(passage, EstimatorConfig())

        def model():
            estimate_two_axle(streams, sim.scenario.vehicle, frequencies_hz=freqs,
                              positions_m=pos, method='model')

        single()
        model()
        times = np.array([(_timed(single), _timed(model)) for _ in range(REPEATS)])
        t_single, t_model = np.median(times, axis=0)
        ratio = float(np.median(times[:, 1] / times[:, 0]))
        ratios.append(ratio)
        flag = '' if ratio <= GOAL_RATIO else '  over the goal'
        print(f'{name:>10}  {t_single:9.3f}  {t_model:8.3f}  {ratio:6.2f}{flag}')
    met = 'met' if max(ratios) <= GOAL_RATIO else 'NOT met'
    print(f'goal <= {GOAL_RATIO:g}x: {met} (worst ratio {max(ratios):.2f})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
