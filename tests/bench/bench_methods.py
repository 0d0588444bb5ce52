"""Time each estimation method of modeshape_estimator.methods on one 15,000-sample passage.

The passage is the paper's bridge and vehicle at 2 m/s (30 m in 15 s at 1 kHz: 15,000
samples between entry and exit, 2.5 s margins on either side). ``residual_*`` use a
two-mass vehicle on an ISO class A road; ``contact_fm`` is timed on both roads (on the
smooth one its force model sees a steady free vibration and keeps the regression; on the
rough one the fit runs). Each method's median of ``REPEATS`` wall-clock times (after one
warm-up call) is printed beside the median of the paper's method as the pipeline runs it
(``pipeline.estimate(passage, EstimatorConfig())``: identification included), timed
alternately with it in the same run, and the ratio of the two; methods over the 100 ms
target are flagged, and those over ``MARGIN_S`` (the margin goal that keeps a loaded
2-core CI machine under the target) are marked (2 cores, noisy: read ratios, not digits).
The best of the repeats is printed too: this machine's speed drifts by up to 1.5x over
minutes (the paper's column shows by how much).
"""
import dataclasses
import sys
import time

import numpy as np

TARGET_S = 0.100
MARGIN_S = 0.060
REPEATS = 7


def _drives():
    from bridge_sim.beam import BeamModel
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    from driveby_studies.drives import simulated_passage
    smooth = load_scenario('paper_2ms')
    p1 = simulated_passage(simulate(smooth), margin_s=2.5)
    axle = {'mass_kg': 1000.0, 'stiffness_n_m': 170000.0}
    rough = load_scenario('paper_rough_a', seed=3,
                          vehicle={'axles': [axle, axle], 'offsets_m': [0.0, 0.725]})
    p2 = simulated_passage(simulate(rough), margin_s=2.5)
    freqs = BeamModel(smooth.bridge).modes(3).frequencies_hz
    return p1, p2, smooth.vehicle.axles[0], freqs


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main():
    """Print each method's median time, the paper's beside it and their ratio; 0 = ran."""
    from modeshape_estimator import methods as M
    from modeshape_estimator import shapes
    from modeshape_estimator.pipeline import estimate, EstimatorConfig
    p1, p2, vehicle, freqs = _drives()
    pos = np.linspace(0.0, 30.0, 21)
    baseline = shapes.sensor_passage(p1)
    p2_single = dataclasses.replace(p2, accel_m_s2=p2.accel_m_s2[:, 0],
                                    chainage_m=p2.chainage_m[:, 0])

    def paper():
        estimate(baseline, EstimatorConfig())
    print(f'passage: {p1.exit_index - p1.entry_index} samples on the bridge, '
          f'{p1.accel_m_s2.size} in the record; target {TARGET_S * 1e3:.0f} ms; '
          f'median of {REPEATS}')
    print(f'{"method":>20} {"median ms":>10} {"best ms":>8} {"paper ms":>9} {"x paper":>8} '
          f'{"x target":>9}')
    cases = [(name, p2 if shapes.get(name).masses == 2 else p1) for name in shapes.names()]
    cases.append(('contact_fm (rough)', p2_single))
    slow = []
    paper()
    for label, p in cases:
        name = label.split()[0]

        def run(name=name, p=p):
            M.estimate_shapes(name, p, vehicle, freqs, pos)
        run()
        t_m, t_p = [], []
        for _ in range(REPEATS):
            t_p.append(_timed(paper))
            t_m.append(_timed(run))
        m, b, lo = float(np.median(t_m)), float(np.median(t_p)), float(np.min(t_m))
        flag = ''
        if m > TARGET_S:
            slow.append(label)
            flag = '  OVER'
        elif m > MARGIN_S:
            flag = f'  over the {MARGIN_S * 1e3:.0f} ms margin'
        print(f'{label:>20} {m * 1e3:10.1f} {lo * 1e3:8.1f} {b * 1e3:9.1f} {m / b:8.2f} '
              f'{m / TARGET_S:9.2f}{flag}')
    print(f'over the 100 ms target: {", ".join(slow)}' if slow else
          'every method under the 100 ms target')
    return 0


if __name__ == '__main__':
    sys.exit(main())
