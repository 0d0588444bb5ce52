"""
Expansion-joint bumps at both supports kept out of the estimate (the paper's vehicle).

The paper's bridge and undamped sprung mass (scenario ``paper_joints``: raised-cosine bumps
0.3 m long at x = 0 and L) at 2, 4 and 8 m/s, with 10 mm and 5 mm bumps and without them,
same seeds, through the sensor model and the estimator's own passage cutter. Without the
removal of the bumps' pulses and of the ringing they set off, these drives give no bridge
peak at all. Compared: the paper's Eq. 39 measure at the 21 nodes against the FE modes,
joints against the same drive without joints; the vehicle frequency against its closed form
``sqrt(k / m) / (2 pi)``; with a seismic-grade accelerometer, each mode within 0.01 of the
ideal sensor's or flagged with the reason; with a damped suspension (5 %), its ratio and
frequency recovered and the shapes again those of the drive without joints.
"""
import math
import re

import numpy as np
import pytest

SPEEDS = (2.0, 4.0, 8.0)
HEIGHTS = (0.01, 0.005)         # bump heights, m
SAME_AS_SMOOTH = 0.002          # |paper MAC with joints - without| per mode
SEISMIC_TO_IDEAL = 0.01         # |paper MAC seismic - ideal| per mode, or flagged
DAMPED = 0.05                   # damping ratio of a damped suspension


def _estimate(speed, height, sensor, zeta=0.0):
    from bridge_sim import simulate_cli
    from bridge_sim.scenario import load_scenario
    from modeshape_estimator.passage import extract_passages
    from modeshape_estimator.pipeline import estimate, EstimatorConfig
    from modeshape_estimator.reference import fe_reference
    from vehicle_sensor.accelerometer import AccelerometerConfig
    from vehicle_sensor.position import PositionConfig
    scenario = load_scenario('paper_joints', speed_m_s=speed, seed=0,
                             joints={'height_m': height, 'length_m': 0.3})
    if zeta:
        vehicle = scenario.vehicle.to_dict()
        axle = dict(vehicle['axles'][0])
        axle['damping_n_s_m'] = 2.0 * zeta * math.sqrt(axle['mass_kg'] * axle['stiffness_n_m'])
        scenario = load_scenario(scenario, vehicle={**vehicle, 'axles': [axle]})
    setup = (simulate_cli.load_sensor('ideal') if sensor == 'ideal' else
             simulate_cli.SensorSetup(AccelerometerConfig.preset(sensor), PositionConfig(), 0))
    drive = simulate_cli.simulate_drive(scenario, setup, passes=1)
    length = float(scenario.bridge.length_m)
    passages = extract_passages(drive.imu_t_ns, drive.imu_f_m_s2, drive.odom_t_ns,
                                drive.odom_x_m, drive.odom_v_m_s, bridge_length_m=length)
    ok = [p for p in passages if p.ok]
    assert len(ok) == 1
    ref = fe_reference(scenario, 3)
    return scenario, estimate(ok[0], EstimatorConfig(bridge_length_m=length, modes=3), ref)


@pytest.fixture(scope='module')
def drives():
    cases = [(v, h, 'ideal') for v in SPEEDS for h in (0.0,) + HEIGHTS]
    cases += [(v, 0.01, 'seismic') for v in SPEEDS]
    cases += [(v, h, 'ideal', DAMPED) for v in (2.0, 8.0) for h in (0.0, 0.01)]
    return {c: _estimate(*c) for c in cases}


def test_a_wheel_hop_at_a_support_is_not_a_joint():
    # a heavy two-axle truck on the smooth road: the deck's slope change at the exit support
    # sets off its axle hop, a transient of the vehicle; the kink itself (the deflected
    # deck's slope meets the level approach; the tyre damper's force steps by c v theta) is
    # in the road the wheel meets, and may be cut there, but nothing on the deck is cut
    from bridge_sim import simulate_cli
    from bridge_sim.scenario import load_scenario
    from modeshape_estimator.passage import extract_passages
    from modeshape_estimator.pipeline import estimate, EstimatorConfig
    scenario = load_scenario('truck', seed=0)
    drive = simulate_cli.simulate_drive(scenario, simulate_cli.load_sensor('ideal'), passes=1)
    (p,) = [p for p in extract_passages(drive.imu_t_ns, drive.imu_f_m_s2, drive.odom_t_ns,
                                        drive.odom_x_m, drive.odom_v_m_s,
                                        bridge_length_m=30.0) if p.ok]
    for note in _removal_notes(estimate(p, EstimatorConfig(modes=3))):
        spans = re.findall(r'(\d+(?:\.\d+)?) to (\d+(?:\.\d+)?) m', note)
        assert spans, note
        for lo, hi in spans:    # within half a metre of a support
            assert float(lo) >= 29.5 or float(hi) <= 0.5, note


def _removal_notes(result):
    return [w for w in result.warnings if 'impulsive road transient' in w]


@pytest.mark.parametrize('height', HEIGHTS)
@pytest.mark.parametrize('speed', SPEEDS)
def test_joints_give_the_shapes_of_the_drive_without_them(drives, speed, height):
    _, smooth = drives[(speed, 0.0, 'ideal')]
    scenario, joints = drives[(speed, height, 'ideal')]
    assert [m.mode for m in joints.modes] == [1, 2, 3]
    assert [m.mode for m in smooth.modes] == [1, 2, 3]
    for mj, ms in zip(joints.modes, smooth.modes):
        assert abs(mj.paper_mac - ms.paper_mac) <= SAME_AS_SMOOTH, mj.mode
        # same bridge: the frequencies agree within a tenth of the Rayleigh resolution v / L
        assert abs(mj.frequency_hz - ms.frequency_hz) <= 0.1 * speed / scenario.bridge.length_m
    # the vehicle frequency of the undamped sprung mass, from the ringing off the bridge
    axle = scenario.vehicle.to_dict()['axles'][0]
    f_v = math.sqrt(axle['stiffness_n_m'] / axle['mass_kg']) / (2.0 * math.pi)
    assert joints.vehicle_frequency_hz == pytest.approx(f_v, rel=1e-3)
    assert joints.vehicle_frequency_source == 'off_bridge'


@pytest.mark.parametrize('speed', (2.0, 8.0))
def test_a_damped_suspension_is_fitted_and_its_ringing_removed(drives, speed):
    _, smooth = drives[(speed, 0.0, 'ideal', DAMPED)]
    scenario, joints = drives[(speed, 0.01, 'ideal', DAMPED)]
    assert [m.mode for m in joints.modes] == [1, 2, 3] == [m.mode for m in smooth.modes]
    for mj, ms in zip(joints.modes, smooth.modes):
        assert abs(mj.paper_mac - ms.paper_mac) <= SAME_AS_SMOOTH, mj.mode
    # the damped natural frequency sqrt(k / m) sqrt(1 - zeta^2) / (2 pi) and the ratio
    axle = scenario.vehicle.to_dict()['axles'][0]
    f_d = math.sqrt(axle['stiffness_n_m'] / axle['mass_kg'] * (1 - DAMPED ** 2)) / (2 * math.pi)
    assert joints.vehicle_frequency_hz == pytest.approx(f_d, rel=1e-3)
    (note,) = _removal_notes(joints)
    assert f'damping ratio {DAMPED:.2g}' in note


@pytest.mark.parametrize('speed', SPEEDS)
def test_what_was_removed_is_reported_at_the_supports(drives, speed):
    _, smooth = drives[(speed, 0.0, 'ideal')]
    assert _removal_notes(smooth) == []
    _, joints = drives[(speed, 0.01, 'ideal')]
    notes = _removal_notes(joints)
    assert len(notes) == 1 and notes[0].startswith('2 impulsive road transient(s)')
    # the two cuts cover the bumps' chainages, -0.15..0.15 m and 29.85..30.15 m
    spans = [s.split(' m (')[0] for s in notes[0].split(' cut out at ')[1].split('; ')[:2]]
    for span, x_j in zip(spans, (0.0, 30.0)):
        lo, hi = (float(v) for v in span.split(' to '))
        assert lo <= x_j - 0.15 + 0.01 and hi >= x_j + 0.15 - 0.01
        assert hi - lo <= 0.3 + 0.1


@pytest.mark.parametrize('speed', SPEEDS)
def test_seismic_sensor_close_to_ideal_or_flagged(drives, speed):
    _, ideal = drives[(speed, 0.01, 'ideal')]
    _, seismic = drives[(speed, 0.01, 'seismic')]
    assert _removal_notes(seismic)
    got = {m.mode: m for m in seismic.modes}
    assert 1 in got
    for m in ideal.modes:
        s = got.get(m.mode)
        if s is None:           # not estimated: said so
            assert any(w.startswith(f'only {len(got)} of 3 bridge peaks found')
                       for w in seismic.warnings)
        elif abs(s.paper_mac - m.paper_mac) > SEISMIC_TO_IDEAL:
            assert not s.trusted
            assert any(w.startswith(f'mode {m.mode}: shape not trusted: ')
                       for w in seismic.warnings)
    assert np.isfinite(seismic.vehicle_frequency_hz)
