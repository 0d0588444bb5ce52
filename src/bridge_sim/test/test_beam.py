"""Beam finite elements against closed-form beam theory."""
import numpy as np
import pytest

from bridge_sim.beam import (BeamConfig, BeamModel, RayleighDamping, shape_functions,
                             shape_slopes, Support)
from bridge_sim.closed_form import ss_frequencies_hz, ss_mode_shapes
from bridge_sim.errors import ConfigError, ModelError

L, E, I, M = 30.0, 27.5e9, 0.175, 1000.0
EI = E * I


def paper_beam(**kw):
    return BeamModel(BeamConfig(L, E, I, M, **kw))


def mac(a, b):
    return float(np.dot(a, b) ** 2 / (np.dot(a, a) * np.dot(b, b)))


def test_simply_supported_frequencies_within_0p1_percent():
    modes = paper_beam(n_elements=20).modes(3)
    exact = ss_frequencies_hz(3, L, EI, M)
    np.testing.assert_allclose(modes.frequencies_hz, exact, rtol=1e-3)
    # The paper's bridge: f1 = 3.83 Hz (Eq. 17).
    assert abs(exact[0] - 3.8288) < 1e-3


def test_simply_supported_shapes_mac_and_mass_normalisation():
    model = paper_beam(n_elements=20)
    modes = model.modes(3)
    x = np.linspace(0, L, 301)
    fe = modes.shapes_at(x)
    ref = ss_mode_shapes(x, 3, L)
    for n in range(3):
        assert mac(fe[:, n], ref[:, n]) >= 0.9999
        assert np.dot(fe[:, n], ref[:, n]) > 0  # sign convention: positive near entry
    gram = modes.shapes.T @ model.mass @ modes.shapes
    np.testing.assert_allclose(gram, np.eye(3), atol=1e-10)
    # Mass-normalised sine: sqrt(2 / (m L)) sin(n pi x / L).
    ref_mn = ss_mode_shapes(x, 3, L, mass_normalised=True, mass_per_length_kg_m=M)
    np.testing.assert_allclose(fe, ref_mn, atol=2e-3 * ref_mn.max())


def test_two_span_continuous_frequencies():
    # Equal spans l: mode 1 has lambda l = pi (each span as simply supported), mode 2
    # lambda l = 3.9266 (each span as clamped-pinned).
    span = 30.0
    cfg = BeamConfig(2 * span, E, I, M, n_elements=40,
                     supports=(Support(0.0), Support(span), Support(2 * span)))
    f = BeamModel(cfg).modes(2).frequencies_hz
    c = np.sqrt(EI / M) / (2 * np.pi)
    np.testing.assert_allclose(f, [(np.pi / span) ** 2 * c, (3.9266 / span) ** 2 * c],
                               rtol=1e-3)


@pytest.mark.parametrize('supports, lam_l', [
    ((Support(0.0, 'fixed'), Support(L, 'fixed')), 4.7300),
    ((Support(0.0, 'fixed'),), 1.8751),                       # cantilever
    ((Support(0.0, 'fixed'), Support(L, 'pinned')), 3.9266),
])
def test_other_support_kinds(supports, lam_l):
    f1 = BeamModel(BeamConfig(L, E, I, M, 20, supports)).modes(1).frequencies_hz[0]
    assert f1 == pytest.approx((lam_l / L) ** 2 * np.sqrt(EI / M) / (2 * np.pi), rel=1e-3)


def test_spring_supports_limit_and_interior_support_is_a_node():
    stiff = BeamModel(BeamConfig(L, E, I, M, 20, (Support(0.0, 'spring', 1e14),
                                                  Support(L, 'spring', 1e14))))
    np.testing.assert_allclose(stiff.modes(3).frequencies_hz,
                               paper_beam(n_elements=20).modes(3).frequencies_hz, rtol=1e-6)
    soft = BeamModel(BeamConfig(L, E, I, M, 20, (Support(0.0, 'spring', 1e4),
                                                 Support(L, 'spring', 1e4))))
    # Rigid-body bounce on two springs below the flexural mode: f = sqrt(2k / (m L)) / 2pi.
    assert soft.modes(1).frequencies_hz[0] == pytest.approx(
        np.sqrt(2e4 / (M * L)) / (2 * np.pi), rel=0.01)
    odd = BeamModel(BeamConfig(L, E, I, M, 20, (Support(0.0), Support(11.3), Support(L))))
    assert np.min(np.abs(odd.nodes_x_m - 11.3)) < 1e-12
    assert odd.nodes_x_m.size == 21


def test_static_point_load_deflection_and_reactions():
    model = paper_beam(n_elements=20)
    p = -9810.0
    for a in (15.0, 7.0, 11.3):
        f = model.point_load(a, p)
        u = model.static_response(f)
        x = model.nodes_x_m
        b = L - a
        # Closed form (Roark): left of the load w = P b x (L^2 - b^2 - x^2) / (6 L EI).
        left = p * b * x * (L ** 2 - b ** 2 - x ** 2) / (6 * L * EI)
        right = p * a * (L - x) * (L ** 2 - a ** 2 - (L - x) ** 2) / (6 * L * EI)
        exact = np.where(x <= a, left, right)
        np.testing.assert_allclose(u[0::2], exact, atol=1e-9 * abs(exact).max())
        r = model.reactions(u, f)
        np.testing.assert_allclose(r, [-p * b / L, -p * a / L], rtol=1e-9)
    u = model.static_response(model.point_load(15.0, p))
    assert u[2 * 10] == pytest.approx(p * L ** 3 / (48 * EI), rel=1e-10)


def test_shape_functions_interpolate_cubics_exactly():
    nodes = np.array([0.0, 1.0, 2.5, 4.0])
    x = np.linspace(-0.5, 4.5, 57)
    dofs, val = shape_functions(nodes, x)
    w = lambda s: 0.3 * s ** 3 - s ** 2 + 2 * s - 1  # noqa: E731
    dw = lambda s: 0.9 * s ** 2 - 2 * s + 2  # noqa: E731
    u = np.zeros(2 * nodes.size)
    u[0::2], u[1::2] = w(nodes), dw(nodes)
    got = np.sum(val * u[dofs], axis=-1)
    inside = (x >= 0) & (x <= 4)
    np.testing.assert_allclose(got[inside], w(x[inside]), atol=1e-12)
    assert np.all(got[~inside] == 0.0)


def test_shape_slopes_are_the_derivative_of_interpolated_cubics():
    """The slope rows reproduce w'(x) of a cubic (in every element, zero off the mesh)."""
    nodes = np.array([0.0, 1.0, 2.5, 4.0])
    x = np.linspace(-0.5, 4.5, 57)
    dofs, _ = shape_functions(nodes, x)
    slopes = shape_slopes(nodes, x)
    dw = lambda s: 0.9 * s ** 2 - 2 * s + 2  # noqa: E731
    u = np.zeros(2 * nodes.size)
    u[0::2], u[1::2] = 0.3 * nodes ** 3 - nodes ** 2 + 2 * nodes - 1, dw(nodes)
    got = np.sum(slopes * u[dofs], axis=-1)
    inside = (x >= 0) & (x <= 4)
    np.testing.assert_allclose(got[inside], dw(x[inside]), atol=1e-12)
    assert np.all(slopes[~inside] == 0.0)


def test_rayleigh_damping_matches_ratios_at_given_modes():
    damping = RayleighDamping((0.02, 0.05), (1, 3))
    model = paper_beam(n_elements=20, damping=damping)
    modes = model.modes(3)
    ratio = np.diag(modes.shapes.T @ model.damping @ modes.shapes) / (2 * modes.omega_rad_s)
    assert ratio[0] == pytest.approx(0.02, rel=1e-9)
    assert ratio[2] == pytest.approx(0.05, rel=1e-9)
    assert 0.0 < ratio[1] < 0.05


def test_validation_names_key_and_value():
    with pytest.raises(ConfigError, match=r'n_elements=0'):
        BeamConfig(L, E, I, M, n_elements=0)
    with pytest.raises(ConfigError, match=r'x_m=31'):
        BeamConfig(L, E, I, M, supports=(Support(0.0), Support(31.0)))
    with pytest.raises(ConfigError, match=r"kind='hinge'"):
        Support(0.0, 'hinge')
    with pytest.raises(ConfigError, match=r'bridge\.colour'):
        BeamConfig.from_dict({'length_m': 1, 'youngs_modulus_pa': 1, 'second_moment_m4': 1,
                              'mass_per_length_kg_m': 1, 'colour': 'red'})
    with pytest.raises(ConfigError, match=r'ratios\[1\]=1.5'):
        RayleighDamping((0.02, 1.5))
    with pytest.raises(ModelError, match='rigid-body'):
        BeamModel(BeamConfig(L, E, I, M, supports=(Support(15.0),)))
