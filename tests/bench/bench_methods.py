"""Time each estimation method of modeshape_estimator.methods on one 15,000-sample passage.

The passage is the paper's bridge and vehicle at 2 m/s (30 m in 15 s at 1 kHz: 15,000
samples between entry and exit, 2.5 s margins on either side). ``residual_*`` use a
two-mass vehicle on an ISO class A road. Prints the best of ``REPEATS`` wall-clock times per
method and its ratio to the 100 ms target (2 cores, noisy: read ratios, not digits).
"""
import time

import numpy as np

TARGET_S = 0.100
REPEATS = 5


def _drives():
    from bridge_sim.beam import BeamModel
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    from modeshape_estimator import methods as M
    smooth = load_scenario('paper_2ms')
    p1 = M.passage_from_simulation(simulate(smooth), margin_s=2.5)
    axle = {'mass_kg': 1000.0, 'stiffness_n_m': 170000.0}
    rough = load_scenario('paper_rough_a', seed=3,
                          vehicle={'axles': [axle, axle], 'offsets_m': [0.0, 0.725]})
    p2 = M.passage_from_simulation(simulate(rough), margin_s=2.5)
    freqs = BeamModel(smooth.bridge).modes(3).frequencies_hz
    return p1, p2, smooth.vehicle.axles[0], freqs


def main():
    """Print each method's time for one passage and the ratio to 100 ms; 0 = ran."""
    from modeshape_estimator import methods as M
    p1, p2, vehicle, freqs = _drives()
    pos = np.linspace(0.0, 30.0, 21)
    print(f'passage: {p1.exit_index - p1.entry_index} samples on the bridge, '
          f'{p1.accel_m_s2.size} in the record; target {TARGET_S * 1e3:.0f} ms')
    print(f'{"method":>14} {"best ms":>9} {"ratio":>7}')
    slow = []
    for name in M.METHODS:
        p = p2 if M.METHODS[name].signal == 'residual' else p1
        repeats = 1 if M.METHODS[name].demodulation == 'force_model' else REPEATS
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            M.estimate_shapes(name, p, vehicle, freqs, pos)
            best = min(best, time.perf_counter() - t0)
        ratio = best / TARGET_S
        if ratio > 1.0:
            slow.append(name)
        print(f'{name:>14} {best * 1e3:9.1f} {ratio:7.2f}')
    if slow:
        print(f'over the 100 ms target: {", ".join(slow)}')
    return 0


if __name__ == '__main__':
    main()
