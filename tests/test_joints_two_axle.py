"""
Expansion-joint bumps under the wheels of two-axle vehicles kept out of the model-based fit.

The paper's bridge (30 m, FE reference at its 21 nodes) crossed by the 12 t truck and the
2.3 t van (scenarios ``truck_joints``, ``van_joints``: raised-cosine bumps 10 mm x 0.3 m at
x = 0 and L) at 2 and 8 m/s, ideal sensors, against the same drive without the joints. Left
in, each wheel's bump (``v^2 z''``, ~9 m/s^2 at 2 m/s, a thousand times the bridge's part
under the wheel) dominates the fit's residual and the unloaded frequencies run off by up to
99 %. Compared: the paper's Eq. 39 MAC per mode against the FE modes, joints against no
joints (within ``SAME_AS_SMOOTH``); the unloaded frequencies of the two drives within a
tenth of the Rayleigh resolution ``v / L``; the cuts at the bumps' chainages.
"""
from dataclasses import replace

import numpy as np
import pytest

from bridge_sim.joints import JointsConfig
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_studies.drives import fe_modes
from modeshape_estimator.reference import paper_mac
from modeshape_estimator.shapes.contact import band_limit_hz
from modeshape_estimator.transients import cut_pulses, GATE_FRACTION
from modeshape_estimator.vehicles import estimate_two_axle, streams_from_simulation
from modeshape_estimator.vehicles.bumps import lowest_mode_hz, settling_samples
from modeshape_estimator.vehicles.contact import _lowpass_gain, TwoAxleParams, AxleParams

POSITIONS = np.linspace(0.0, 30.0, 21)
SAME_AS_SMOOTH = 0.002          # |paper MAC with joints - without| per mode
CASES = [(name, speed) for name in ('truck_joints', 'van_joints') for speed in (2.0, 8.0)]


def _estimate(scenario):
    freqs, ref = fe_modes(scenario, 3, POSITIONS)
    est = estimate_two_axle(streams_from_simulation(simulate(scenario)), scenario.vehicle,
                            frequencies_hz=freqs, positions_m=POSITIONS, method='model')
    return est, [paper_mac(s, r) for s, r in zip(est.shapes.shapes, ref)]


@pytest.fixture(scope='module', params=CASES, ids=[f'{n}-{v:g}' for n, v in CASES])
def drives(request):
    name, speed = request.param
    joints = replace(load_scenario(name), speed_m_s=speed)
    smooth = replace(joints, joints=JointsConfig())
    return joints, _estimate(joints), _estimate(smooth)


def test_joints_give_the_shapes_and_frequencies_of_the_drive_without_them(drives):
    scenario, (joints, mj), (smooth, ms) = drives
    assert min(ms) >= 0.99, ms                  # the smooth drive's own target
    assert np.all(np.abs(np.array(mj) - np.array(ms)) <= SAME_AS_SMOOTH), (mj, ms)
    resolution = scenario.speed_m_s / scenario.bridge.length_m
    assert np.all(np.abs(joints.unloaded_frequencies_hz - smooth.unloaded_frequencies_hz)
                  <= 0.1 * resolution)
    assert np.all(np.abs(joints.frequencies_hz - smooth.frequencies_hz) <= 0.1 * resolution)


def test_the_cuts_are_reported_at_the_bumps(drives):
    scenario, (joints, _), (smooth, _) = drives
    assert smooth.transients == ()
    (note,) = joints.transients
    assert note.startswith('4 road pulse(s)')
    spans = [s.split(' m (')[0].split(' wheel ')[1] for s in note.split(': ', 1)[1].split('; ')]
    v = scenario.speed_m_s
    # a cut covers the bump, the low-pass's ringing down to the gate (1 % of the peak, the
    # step at the bump's edge) and its settling on either side, no more
    fs = 1.0 / scenario.dt_s
    lowpass = band_limit_hz(fs, fe_modes(scenario, 3, POSITIONS)[0])
    pad_m = v * (settling_samples(fs, lowpass, GATE_FRACTION) + settling_samples(fs, lowpass)
                 + 1) / fs
    for span, x_j in zip(spans, (0.0, 30.0, 0.0, 30.0)):
        lo, hi = (float(x) for x in span.split(' to '))
        assert lo <= x_j - 0.15 and hi >= x_j + 0.15, span
        assert hi - lo <= 0.3 + 2.0 * pad_m + 0.01, span       # the note's rounding to cm


def test_lowest_vehicle_mode_is_the_closed_form_of_rigid_axles():
    # axles of vanishing mass: heave sqrt(2 k / M), pitch sqrt(2 k a^2 / J) with k the
    # suspension and the tyre in series, a symmetric vehicle
    k_s, k_t, mass, inertia, arm = 1.0e6, 1.0e6, 1.0e4, 2.0e4, 2.0
    axle = AxleParams(arm, 1e-6, k_s, k_t)
    v = TwoAxleParams(mass, inertia, (axle, axle._replace(position_m=-arm)))
    k = k_s * k_t / (k_s + k_t)
    heave, pitch = np.sqrt(2 * k / mass), np.sqrt(2 * k * arm ** 2 / inertia)
    assert lowest_mode_hz(v) == pytest.approx(min(heave, pitch) / (2 * np.pi), rel=1e-6)
    # the truck of the scenarios: its bounce, 1.55 Hz (rigid-ground modes in its YAML)
    assert lowest_mode_hz(load_scenario('truck').vehicle) == pytest.approx(1.55, abs=0.01)


def test_the_settling_of_the_contact_low_pass():
    # a step through the zero-phase low-pass, filtered here by its gain on a long record,
    # is within the level from the settling time on, and not one sample before
    fs, lp, level = 1000.0, 80.0, 1e-4
    n = settling_samples(fs, lp, level)
    size = 1 << 14
    step = np.r_[np.zeros(size // 2), np.ones(size // 2)]
    f = np.fft.rfftfreq(2 * size, 1.0 / fs)
    out = np.fft.irfft(np.fft.rfft(np.r_[step, step[::-1]]) * _lowpass_gain(f, lp))[:size]
    after = np.abs(out[size // 2:size // 2 + 200] - 1.0)
    assert np.all(after[n:] <= level) and after[n - 1] > level
    # it scales with the period of the corner
    assert settling_samples(fs, lp / 2, level) == pytest.approx(2 * n, abs=2)


def test_a_bump_pulse_is_cut_and_a_kink_is_not():
    fs, v, h, length = 1000.0, 2.0, 0.01, 0.3
    t = np.arange(20000) / fs
    x = v * t - 5.0
    bridge = 1e-2 * np.sin(2 * np.pi * 3.9 * t) * ((x > 0) & (x < 30))
    inside = np.abs(x - 10.0) < length / 2
    # the contact acceleration of the raised-cosine bump: the second difference of the
    # sampled road, so its moments of order 0 and 1 vanish as the road's
    road = np.where(inside, h / 2 * (1.0 + np.cos(2 * np.pi * (x - 10.0) / length)), 0.0)
    pulse = np.zeros_like(road)
    pulse[1:-1] = fs ** 2 * (road[2:] - 2.0 * road[1:-1] + road[:-2])
    entry, exit_ = int(np.searchsorted(x, 0.0)), int(np.searchsorted(x, 30.0))
    out, cut = cut_pulses(bridge + pulse, fs, entry, exit_, x, longest=700, pad=5)
    (c,) = cut
    assert c.start_m <= 10.0 - length / 2 and c.end_m >= 10.0 + length / 2
    assert c.end_m - c.start_m <= length + 2 * (5 + 1) * v / fs
    keep = np.ones(t.size, bool)
    keep[c.start_index:c.end_index + 1] = False
    assert np.array_equal(out[keep], bridge[keep])
    # over the cut, the line with the moments of the bridge's part there (its slow part)
    seg = bridge[~keep]
    assert np.max(np.abs(out[~keep] - seg.mean())) <= np.max(np.abs(seg)) + 1e-12
    # a one-signed pulse (a change of the road's slope) stays, and so does a clean record
    kink = np.where(inside, np.abs(pulse), 0.0)
    same, none = cut_pulses(bridge + kink, fs, entry, exit_, x, longest=700, pad=5)
    assert none == () and np.array_equal(same, bridge + kink)
    clean = bridge + 0.0
    assert cut_pulses(clean, fs, entry, exit_, x, longest=700)[0] is clean


def test_replay_of_a_drive_over_joints_gives_the_fe_shapes(tmp_path):
    # the recorded route (every accelerometer in the bag): the start frequencies come from
    # the paper's pipeline on the front wheel's contact signal, where the deck's forced
    # response to the truck's body ringing after the joint peaks near its bounce (1.5 Hz);
    # the vehicle's lowest mode is kept out of the bridge peaks
    import io
    import json
    from bridge_sim import simulate_cli
    from modeshape_estimator import replay_cli
    from modeshape_estimator.reference import fe_reference
    scenario = load_scenario('truck_joints')
    sensor = simulate_cli.load_sensor('ideal')
    bag = simulate_cli.write_drive(tmp_path / 'bag', simulate_cli.simulate_drive(
        scenario, sensor), scenario.to_yaml(), sensor)
    err = io.StringIO()
    code = replay_cli.main([str(bag), '--imu-topic', '/vehicle/body_front/imu', '--json',
                            str(tmp_path / 'r.json')], stdout=io.StringIO(), stderr=err)
    assert code == 0, err.getvalue()
    doc = json.loads((tmp_path / 'r.json').read_text())
    fe = fe_reference(scenario, 3)
    assert [m['mode'] for m in doc['modes']] == [1, 2, 3]
    for m in doc['modes']:
        truth = fe.shapes_at(np.asarray(m['positions_m']))[m['mode'] - 1]
        assert paper_mac(np.asarray(m['shape']), truth) >= 0.99, m['mode']
        assert abs(m['unloaded_frequency_hz'] / fe.frequency_hz(m['mode']) - 1.0) < 0.01
        assert m['trusted'], m['trust']['reason']
    assert any(w.startswith('4 road pulse(s)') for w in doc['warnings'])
