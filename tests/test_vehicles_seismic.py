"""
Seismic-grade accelerometers on the two-axle vehicles: the ideal sensors' shapes, or a flag.

The paper's bridge (FE reference at 21 nodes) crossed by the 12 t truck and the 2.3 t van
on a smooth road at 2 and 8 m/s, the van on ISO class A at 4 m/s and the truck on class A at
2 m/s (road seed 0), the truck over 10 mm joints at 2 m/s and the van over them at 8 m/s,
every accelerometer (two body, two axle) seen through ``vehicle_sensor``'s model with the
``seismic`` preset (0.1 ug/sqrt(Hz), 50 ug bias, bias
walk, 0.05 % scale error, 24 bits over +/- 2 g, its anti-alias low-pass), against the same
drive with ideal sensors. The issue's target: each mode's paper MAC within 0.01 of the ideal
sensors' value, or the mode not trusted with the reason.

The anti-alias low-pass delays the data behind their stamps by its group delay
(:attr:`~vehicle_sensor.accelerometer.Accelerometer.group_delay_s`, 2.6 ms at 1 kHz), which
the passage cutter takes off the stamps when told (``imu_delay_s``). Taken off, every case
is within 0.01 on the smooth roads. Left on, the fit's timing check
(:func:`~modeshape_estimator.vehicles.from_record.model_fit_checked`) finds that delay, on
the smooth and the class A roads, and refits at it: each mode within 0.01 of the ideal
sensors again, the correction said in the trust (uncorrected, the truck's mode 3 at 2 m/s
would be 0.09 off, on class A 0.13).
The van's axles over the joints at 8 m/s exceed the preset's +/- 2 g: the clipped streams
are named and no mode is trusted.
"""
import functools

import numpy as np
import pytest

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_studies.drives import fe_modes, preset_streams
from modeshape_estimator.reference import paper_mac
from modeshape_estimator.vehicles import estimate_two_axle, streams_from_simulation
from modeshape_estimator.vehicles.from_record import model_fit_checked
from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig

POSITIONS = np.linspace(0.0, 30.0, 21)
SEISMIC_TO_IDEAL = 0.01         # |paper MAC seismic - ideal| per mode, or not trusted
#: (scenario, speed override or None, rough road)
CASES = (('truck', None, False), ('truck_8ms', None, False), ('van', None, False),
         ('van_8ms', None, False), ('van_rough_a_4ms', None, True),
         ('truck_rough_a', None, True), ('truck_joints', None, False),
         ('van_joints', 8.0, False))


def _seismic(sim, streams, *, delay_off):
    """The streams seen through the seismic preset (one seed per sensor), and its delay."""
    delay_s = Accelerometer(AccelerometerConfig.preset('seismic'),
                            input_rate_hz=streams.fs_hz).group_delay_s
    return preset_streams(sim, streams, 'seismic', delay_off=delay_off), delay_s


def _fit(streams, scenario, freqs, rough):
    est = estimate_two_axle(streams, scenario.vehicle, frequencies_hz=freqs,
                            positions_m=POSITIONS, method='model',
                            identify='residual' if rough else 'front', cancel_road=rough)
    checked = model_fit_checked(est, streams, scenario.vehicle, POSITIONS, cancel_road=rough)
    return checked.estimate, checked.timing, checked.trust


#: The drives without joints, smooth and class A
DELAYED = tuple(c for c in CASES if not c[0].endswith('joints'))


@functools.lru_cache(maxsize=None)
def _case(name, speed, rough):
    scenario = load_scenario(name, **({} if speed is None else {'speed_m_s': speed}))
    sim = simulate(scenario)
    freqs, ref = fe_modes(scenario, 3, POSITIONS)
    streams = streams_from_simulation(sim)
    out = {}
    for label, st in (('ideal', streams),
                      ('seismic', _seismic(sim, streams, delay_off=True)[0])):
        est, timing, trust = _fit(st, scenario, freqs, rough)
        out[label] = ([paper_mac(s, r) for s, r in zip(est.shapes.shapes, ref)], timing,
                      trust)
    return name, rough, sim, streams, freqs, ref, out


@pytest.fixture(scope='module', params=CASES, ids=[c[0] for c in CASES])
def case(request):
    return _case(*request.param)


#: Words of the reasons of an untrusted mode (:func:`~.fit_trust.fit_trust`)
REASONS = ('out of limits', 'disagree', 'SNR', 'timing', 'saturated')


def test_seismic_sensors_give_the_ideal_shapes_or_say_why_not(case):
    name, rough, *_, out = case
    ideal, _, _ = out['ideal']
    seismic, timing, trust = out['seismic']
    for k, (mi, ms, tr) in enumerate(zip(ideal, seismic, trust)):
        if abs(ms - mi) > SEISMIC_TO_IDEAL:
            assert not tr['trusted'], (name, k + 1, mi, ms, tr['reason'])
            assert any(w in tr['reason'] for w in REASONS), tr['reason']
    if name == 'van_joints':
        # the van's axles over a 10 mm joint at 8 m/s reach 2 g up, the seismic preset's
        # range: clipped, and said so
        assert all(not tr['trusted'] and 'saturated' in tr['reason'] for tr in trust)
        assert trust[0]['saturated'] and not out['ideal'][2][0]['saturated']
    elif not rough:
        # no escape on a smooth road: every mode within the target, the timing right
        assert np.all(np.abs(np.array(seismic) - np.array(ideal)) <= SEISMIC_TO_IDEAL), name
        assert timing is not None and timing.consistent and not timing.corrected
        assert out['ideal'][1].consistent


@pytest.mark.parametrize('spec', DELAYED, ids=[c[0] for c in DELAYED])
def test_an_unknown_sensor_delay_is_found_and_corrected(spec):
    name, rough, sim, streams, freqs, ref, out = _case(*spec)
    late, delay_s = _seismic(sim, streams, delay_off=False)
    est, timing, trust = _fit(late, sim.scenario, freqs, rough)
    # the anti-alias filter's group delay, and the fit made there: on a smooth road (the
    # top mode's residual marks it) to a phase error of 0.05 rad at the top mode; on a road
    # the fit cancels, the top mode's lobe SNR marks it, to the check's own resolution
    # (half a sample)
    tol = 0.5 / streams.fs_hz if rough else 0.05 / (2.0 * np.pi * float(freqs[-1]))
    assert timing.offset_s == pytest.approx(delay_s, abs=tol), name
    assert not timing.consistent and timing.corrected
    macs = [paper_mac(s, r) for s, r in zip(est.shapes.shapes, ref)]
    ideal, _, ideal_trust = out['ideal']
    assert np.all(np.abs(np.array(macs) - np.array(ideal)) <= SEISMIC_TO_IDEAL), (name, macs)
    for tr, it in zip(trust, ideal_trust):
        assert tr['trusted'] == it['trusted'] and tr['timing_corrected']
        assert 'timing corrected' in tr['reason'] and 'imu_delay_s=' in tr['reason']
        assert tr['timing_offset_s'] == pytest.approx(timing.offset_s)
