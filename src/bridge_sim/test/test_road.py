"""Road under the wheels: measured CSV profiles and expansion-joint bumps."""
import numpy as np
import pytest
import scipy.integrate

from bridge_sim.errors import ConfigError, ScenarioError
from bridge_sim.joints import bump_profile, Joint, JointsConfig
from bridge_sim.measured_profile import MeasuredProfile
from bridge_sim.scenario import load_scenario, Scenario
from bridge_sim.simulation import road_under, simulate

G = 9.81


def write_profile(path, x, z, header='x_m,elevation_m'):
    lines = [header] + [f'{float(a)!r},{float(b)!r}' for a, b in zip(x, z)]
    path.write_text('\n'.join(lines) + '\n')


def test_csv_profile_gives_the_drive_of_the_same_profile_in_memory(tmp_path):
    """
    A CSV of the in-memory class A road drives the truck as that road does.

    The road of ``truck_rough_a`` is sampled every 1/640 m into a CSV (relative path
    next to the YAML); the
    spline through the samples differs from it by ~(2 pi / 64)^4 / 384 of the shortest
    wave; and the rear axle meets the same road d/v later.
    """
    iso = load_scenario('truck_rough_a')
    x = np.arange(-30.0, 45.0, 1.0 / 640.0)
    write_profile(tmp_path / 'my_road.csv', x, road_under(iso, x)[0])
    doc = iso.to_dict()
    doc['roughness'] = {'profile_csv': 'my_road.csv'}
    text = Scenario.from_dict(doc, base_dir=tmp_path).to_yaml()
    (tmp_path / 'measured.yaml').write_text(text.replace(
        str(tmp_path / 'my_road.csv'), 'my_road.csv'))
    measured = load_scenario(str(tmp_path / 'measured.yaml'))
    assert measured.roughness.profile_csv == str((tmp_path / 'my_road.csv').resolve())
    a, b = simulate(iso), simulate(measured)
    np.testing.assert_allclose(b.road_m, a.road_m, rtol=0, atol=1e-6 * np.ptp(a.road_m))
    for sa, sb in zip(a.sensors, b.sensors):
        f = sa.specific_force_m_s2
        assert np.max(np.abs(sb.specific_force_m_s2 - f)) <= 1e-4 * np.ptp(f), sa.name
    lag = int(round(iso.vehicle.wheelbase_m / iso.speed_m_s / iso.dt_s))
    np.testing.assert_allclose(b.road_m[lag:, 1], b.road_m[:-lag, 0], atol=1e-12)


@pytest.mark.parametrize('content, match', [
    (None, 'does not exist'),
    ('x,z\n0,0\n1,0\n', 'must name the columns'),
    ('x_m,elevation_m\n0,0\n2,0\n1,0\n', 'increase strictly'),
    ('x_m,elevation_m\n0,0\n1,nan\n2,0\n', 'non-finite'),
    ('x_m,elevation_m\n0,0\n1,abc\n', 'row 3'),
    ('x_m,elevation_m\n0,0\n', 'need >= 2'),
])
def test_bad_profile_files_get_one_line_errors(tmp_path, content, match):
    if content is not None:
        (tmp_path / 'road.csv').write_text(content)
    doc = load_scenario('paper_2ms').to_dict()
    doc['roughness'] = {'profile_csv': 'road.csv'}
    import yaml
    (tmp_path / 's.yaml').write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError, match=match) as err:
        load_scenario(str(tmp_path / 's.yaml'))
    assert '\n' not in str(err.value)


def test_profile_and_class_exclude_each_other(tmp_path):
    write_profile(tmp_path / 'r.csv', [0.0, 1.0, 2.0], [0.0, 1e-3, 0.0])
    with pytest.raises(ConfigError, match='give one of them'):
        load_scenario('paper_2ms', roughness={'road_class': 'A',
                                              'profile_csv': str(tmp_path / 'r.csv')})


def test_measured_profile_holds_its_end_values_outside():
    p = MeasuredProfile([0.0, 1.0, 2.0, 3.0], [1.0, 2.0, 0.0, 4.0])
    z, dz = p.evaluate(np.array([-5.0, 0.0, 2.0, 3.0, 9.0]))
    np.testing.assert_allclose(z, [1.0, 1.0, 0.0, 4.0, 4.0])
    assert dz[0] == 0.0 and dz[-1] == 0.0


def test_bump_shape_height_length_and_slope():
    j = (Joint(5.0, 0.01, 0.3),)
    x = np.linspace(4.0, 6.0, 20001)
    z, dz = bump_profile(j, x)
    assert z.max() == pytest.approx(0.01, rel=1e-9) and x[np.argmax(z)] == pytest.approx(5.0)
    assert np.all(z[np.abs(x - 5.0) >= 0.15] == 0.0)
    np.testing.assert_allclose(np.gradient(z, x), dz, atol=1e-3 * np.max(np.abs(dz)))
    # Area of a raised cosine: h l / 2.
    assert np.trapezoid(z, x) == pytest.approx(0.5 * 0.01 * 0.3, rel=1e-6)


def test_joints_at_every_support_and_listed():
    cfg = JointsConfig.from_dict({'height_m': 0.01, 'length_m': 0.3,
                                  'bumps': [{'x_m': -2.0, 'height_m': 0.005, 'length_m': 0.2}]})
    assert [b.x_m for b in cfg.resolve([0.0, 30.0])] == [0.0, 30.0, -2.0]
    assert JointsConfig.from_dict(cfg.to_dict()) == cfg
    assert not JointsConfig().enabled
    sc = load_scenario('two_span', joints={'height_m': 0.01})
    z = road_under(sc, np.array([s.x_m for s in sc.bridge.supports]))[0]
    np.testing.assert_allclose(z, 0.01)
    with pytest.raises(ConfigError, match='joints.length_m'):
        JointsConfig(0.01, 0.0)


def _sdof_bump(t, t0, h, length, speed, w):
    """Closed-form response of an undamped sprung mass (rigid ground) to one bump."""
    om = 2 * np.pi * speed / length
    tb = length / speed
    r = w ** 2 / (w ** 2 - om ** 2)

    def inside(s):
        q = 0.5 * h * (1 - r * np.cos(om * s) + (r - 1) * np.cos(w * s))
        v = 0.5 * h * (r * om * np.sin(om * s) - (r - 1) * w * np.sin(w * s))
        return q, v

    s = t - t0
    q, _ = inside(np.clip(s, 0.0, tb))
    qb, vb = inside(tb)
    after = qb * np.cos(w * (s - tb)) + vb / w * np.sin(w * (s - tb))
    return np.where(s <= 0, 0.0, np.where(s < tb, q, after))


def test_joint_on_the_approach_adds_the_closed_form_sdof_response():
    """
    A bump on the approach adds the closed-form sprung-mass response.

    Bump at x = -3 m on the (rigid) approach: the drive with it minus the drive
    without equals the closed-form undamped sprung-mass response up to the bridge entry
    (the system is linear). Newmark's period error (w dt)^2 / 12 ~ 1.4e-5 bounds it.
    """
    base = load_scenario('paper_2ms', approach_m=5.0, exit_m=0.0)
    bump = base.with_overrides(joints=[{'x_m': -3.0, 'height_m': 0.01, 'length_m': 0.3}])
    a, b = simulate(base), simulate(bump)
    axle = base.vehicle.axles[0]
    w = axle.omega_rad_s
    off = a.chainage_m[:, 0] < -0.2
    t0 = (-3.0 - 0.15 + 5.0) / base.speed_m_s
    q = _sdof_bump(a.time_s, t0, 0.01, 0.3, base.speed_m_s, w)
    dq = b.body_disp_m[:, 0] - a.body_disp_m[:, 0]
    assert np.max(np.abs(dq[off] - q[off])) <= 2e-3 * 0.01
    road = bump_profile(bump.joints.resolve([]), a.chainage_m[:, 0])[0]
    acc = w ** 2 * (road - q)
    dacc = b.specific_force_m_s2 - a.specific_force_m_s2
    assert np.max(np.abs(dacc[off] - acc[off])) <= 5e-3 * np.max(np.abs(acc))


def test_joints_at_the_supports_of_a_rigid_bridge_add_the_damped_sdof_response():
    """
    Joints at the supports of a rigid deck add the damped sprung-mass response.

    Bumps at both supports of a very stiff deck (EI x 1e4): the drive with them minus
    without is the damped sprung mass's response to the two bumps on rigid ground,
    integrated here by scipy (RK45, tight tolerances).
    """
    sc = load_scenario('paper_joints', exit_m=2.0,
                       vehicle={'mass_kg': 1000.0, 'stiffness_n_m': 170e3,
                                'damping_n_s_m': 2e3})
    stiff = sc.with_overrides(bridge={**sc.bridge.to_dict(), 'youngs_modulus_pa': 27.5e13})
    a, b = simulate(stiff.with_overrides(joints=None)), simulate(stiff)
    m, k, c = 1000.0, 170e3, 2e3
    joints = stiff.joints.resolve([0.0, 30.0])

    def rhs(t, y):
        x = -5.0 + 2.0 * t
        z, dz = bump_profile(joints, np.array([x]))
        return [y[1], (k * (z[0] - y[0]) + c * (2.0 * dz[0] - y[1])) / m]

    sol = scipy.integrate.solve_ivp(rhs, (0.0, a.time_s[-1]), [0.0, 0.0], t_eval=a.time_s,
                                    rtol=1e-10, atol=1e-13, max_step=0.01)
    dq = b.body_disp_m[:, 0] - a.body_disp_m[:, 0]
    assert np.max(np.abs(sol.y[0])) > 0.5 * 0.01
    assert np.max(np.abs(dq - sol.y[0])) <= 3e-3 * np.max(np.abs(sol.y[0]))
