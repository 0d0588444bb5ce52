"""
Euler-Bernoulli beam finite elements: Hermite cubic elements with consistent mass.

Degrees of freedom are ordered per node ``[w_0, theta_0, w_1, theta_1, ...]`` with the
vertical displacement ``w`` (m, positive up) and the rotation ``theta = dw/dx`` (rad).
Supports (pinned, fixed, vertical spring) may sit at any chainage; the mesh is built so
that every support is a node. The reduced (free-DOF) matrices are banded with half
bandwidth 3, which :mod:`bridge_sim.simulation` exploits.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg

from bridge_sim.errors import check_keys, check_number, ConfigError, ModelError

SUPPORT_KINDS = ('pinned', 'fixed', 'spring')


@dataclass(frozen=True)
class Support:
    """
    A support of the beam at chainage ``x_m``.

    ``kind`` is ``'pinned'`` (vertical displacement fixed, rotation free; also a roller),
    ``'fixed'`` (displacement and rotation fixed) or ``'spring'`` (vertical spring of
    ``stiffness_n_m`` N/m, rotation free).
    """

    x_m: float
    kind: str = 'pinned'
    stiffness_n_m: float | None = None

    def __post_init__(self):
        object.__setattr__(self, 'x_m', check_number('support.x_m', self.x_m))
        if self.kind not in SUPPORT_KINDS:
            msg = f'support.kind={self.kind!r} must be one of {", ".join(SUPPORT_KINDS)}'
            raise ConfigError(msg)
        if self.kind == 'spring':
            k = check_number('support.stiffness_n_m', self.stiffness_n_m, low=0.0,
                             low_open=True)
            object.__setattr__(self, 'stiffness_n_m', k)
        elif self.stiffness_n_m is not None:
            msg = (f'support.stiffness_n_m={self.stiffness_n_m!r} is only allowed with '
                   f"kind 'spring' (kind is {self.kind!r})")
            raise ConfigError(msg)

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with keys ``x_m``, ``kind``, ``stiffness_n_m``."""
        check_keys('support', d, ('x_m', 'kind', 'stiffness_n_m'), ('x_m',))
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        d = {'x_m': self.x_m, 'kind': self.kind}
        if self.stiffness_n_m is not None:
            d['stiffness_n_m'] = self.stiffness_n_m
        return d


@dataclass(frozen=True)
class RayleighDamping:
    """
    Rayleigh damping ``C = alpha M + beta K`` fitted to two modal damping ratios.

    ``ratios`` (dimensionless, e.g. 0.02) hold at the (1-based) ``modes`` of the undamped
    bridge; between them the ratio is lower, outside higher.
    """

    ratios: tuple = (0.02, 0.02)
    modes: tuple = (1, 2)

    def __post_init__(self):
        for name, seq in (('ratios', self.ratios), ('modes', self.modes)):
            if not isinstance(seq, (tuple, list)) or len(seq) != 2:
                msg = f'damping.{name}={seq!r} must be a pair of values'
                raise ConfigError(msg)
        r = tuple(check_number(f'damping.ratios[{i}]', v, low=0.0, high=1.0, high_open=True)
                  for i, v in enumerate(self.ratios))
        m = tuple(check_number(f'damping.modes[{i}]', v, low=1, integer=True)
                  for i, v in enumerate(self.modes))
        if m[0] == m[1]:
            msg = f'damping.modes={self.modes!r} must name two different modes'
            raise ConfigError(msg)
        object.__setattr__(self, 'ratios', r)
        object.__setattr__(self, 'modes', m)

    def coefficients(self, omega_i, omega_j):
        """Return ``(alpha, beta)`` for the circular frequencies (rad/s) of the two modes."""
        a = np.array([[1.0 / (2.0 * omega_i), omega_i / 2.0],
                      [1.0 / (2.0 * omega_j), omega_j / 2.0]])
        alpha, beta = np.linalg.solve(a, np.asarray(self.ratios, float))
        return float(alpha), float(beta)

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping with keys ``ratios`` and ``modes``."""
        check_keys('damping', d, ('ratios', 'modes'))
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {'ratios': list(self.ratios), 'modes': list(self.modes)}


@dataclass(frozen=True)
class BeamConfig:
    """
    Uniform Euler-Bernoulli beam of ``length_m`` from chainage 0 (entry) to L (exit).

    ``supports`` default to pinned supports at both ends (a simply supported span).
    ``n_elements`` is the total number of elements; they are shared among the segments
    between supports in proportion to length (uniform within a segment).
    """

    length_m: float
    youngs_modulus_pa: float
    second_moment_m4: float
    mass_per_length_kg_m: float
    n_elements: int = 20
    supports: tuple = ()
    damping: RayleighDamping | None = None

    def __post_init__(self):
        length = check_number('bridge.length_m', self.length_m, low=0.0, low_open=True)
        object.__setattr__(self, 'length_m', length)
        for name in ('youngs_modulus_pa', 'second_moment_m4', 'mass_per_length_kg_m'):
            v = check_number(f'bridge.{name}', getattr(self, name), low=0.0, low_open=True)
            object.__setattr__(self, name, v)
        n = check_number('bridge.n_elements', self.n_elements, low=1, high=100000,
                         integer=True)
        object.__setattr__(self, 'n_elements', n)
        sup = self.supports or (Support(0.0), Support(length))
        sup = tuple(s if isinstance(s, Support) else Support.from_dict(s) for s in sup)
        for s in sup:
            if not 0.0 <= s.x_m <= length:
                msg = f'support x_m={s.x_m!r} lies outside the bridge [0, {length:g}] m'
                raise ConfigError(msg)
        xs = [s.x_m for s in sup]
        if len(set(xs)) != len(xs):
            msg = f'two supports share a chainage: {xs!r}'
            raise ConfigError(msg)
        object.__setattr__(self, 'supports', tuple(sorted(sup, key=lambda s: s.x_m)))
        if self.damping is not None and not isinstance(self.damping, RayleighDamping):
            object.__setattr__(self, 'damping', RayleighDamping.from_dict(self.damping))

    @property
    def flexural_rigidity_n_m2(self):
        """Return EI (N m^2)."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @classmethod
    def from_dict(cls, d):
        """Build from a mapping (keys as the fields; ``supports`` a list of mappings)."""
        keys = ('length_m', 'youngs_modulus_pa', 'second_moment_m4', 'mass_per_length_kg_m',
                'n_elements', 'supports', 'damping')
        check_keys('bridge', d, keys, keys[:4])
        d = dict(d)
        if 'supports' in d:
            if not isinstance(d['supports'], (list, tuple)):
                msg = f'bridge.supports={d["supports"]!r} must be a list of supports'
                raise ConfigError(msg)
            d['supports'] = tuple(Support.from_dict(s) for s in d['supports'])
        if d.get('damping') is not None:
            d['damping'] = RayleighDamping.from_dict(d['damping'])
        return cls(**d)

    def to_dict(self):
        """Return a plain mapping (YAML-safe)."""
        return {
            'length_m': self.length_m,
            'youngs_modulus_pa': self.youngs_modulus_pa,
            'second_moment_m4': self.second_moment_m4,
            'mass_per_length_kg_m': self.mass_per_length_kg_m,
            'n_elements': self.n_elements,
            'supports': [s.to_dict() for s in self.supports],
            'damping': None if self.damping is None else self.damping.to_dict(),
        }


def element_matrices(length_m, ei_n_m2, mass_per_length_kg_m):
    """Return the 4x4 stiffness and consistent mass matrices of a Hermite beam element."""
    h = length_m
    k = ei_n_m2 / h ** 3 * np.array([
        [12.0, 6 * h, -12.0, 6 * h],
        [6 * h, 4 * h * h, -6 * h, 2 * h * h],
        [-12.0, -6 * h, 12.0, -6 * h],
        [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    m = mass_per_length_kg_m * h / 420.0 * np.array([
        [156.0, 22 * h, 54.0, -13 * h],
        [22 * h, 4 * h * h, 13 * h, -3 * h * h],
        [54.0, 13 * h, 156.0, -22 * h],
        [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    return k, m


def _element_coordinates(nodes_x_m, x_m):
    """Element index, length, local coordinate ``xi`` in [0, 1] and on-mesh mask of ``x_m``."""
    nodes = np.asarray(nodes_x_m, float)
    x = np.asarray(x_m, float)
    e = np.clip(np.searchsorted(nodes, x, side='right') - 1, 0, nodes.size - 2)
    h = nodes[e + 1] - nodes[e]
    return e, h, (x - nodes[e]) / h, (x >= nodes[0]) & (x <= nodes[-1])


def shape_functions(nodes_x_m, x_m):
    """
    Hermite cubic shape functions of a mesh at chainages ``x_m``.

    Parameters
    ----------
    nodes_x_m : array_like, shape (n_nodes,)
        Increasing node chainages (m).
    x_m : array_like
        Chainages (m) at which to evaluate; points outside the mesh get zero weights.

    Returns
    -------
    dofs : ndarray of int64, shape x.shape + (4,)
        Global DOF indices ``[w_e, theta_e, w_e+1, theta_e+1]`` of the element holding x.
    values : ndarray of float64, shape x.shape + (4,)
        Weights such that ``w(x) = values . u[dofs]``.

    """
    e, h, xi, on = _element_coordinates(nodes_x_m, x_m)
    xi2 = xi * xi
    xi3 = xi2 * xi
    values = np.stack([1.0 - 3.0 * xi2 + 2.0 * xi3,
                       h * (xi - 2.0 * xi2 + xi3),
                       3.0 * xi2 - 2.0 * xi3,
                       h * (xi3 - xi2)], axis=-1)
    values = np.where(on[..., None], values, 0.0)
    dofs = 2 * e[..., None] + np.arange(4)
    return dofs.astype(np.int64), values


def shape_slopes(nodes_x_m, x_m):
    """
    Slopes ``dN/dx`` of the Hermite shape functions of :func:`shape_functions`.

    Parameters
    ----------
    nodes_x_m : array_like, shape (n_nodes,)
        Increasing node chainages (m).
    x_m : array_like
        Chainages (m); points outside the mesh get zero slopes.

    Returns
    -------
    ndarray of float64, shape x.shape + (4,)
        Weights such that ``dw/dx(x) = slopes . u[dofs]`` (``dofs`` as in
        :func:`shape_functions`).

    """
    _, h, xi, on = _element_coordinates(nodes_x_m, x_m)
    xi2 = xi * xi
    slopes = np.stack([6.0 * (xi2 - xi) / h,
                       1.0 - 4.0 * xi + 3.0 * xi2,
                       6.0 * (xi - xi2) / h,
                       3.0 * xi2 - 2.0 * xi], axis=-1)
    return np.where(on[..., None], slopes, 0.0)


def mesh_nodes(config):
    """Return node chainages (m) such that every support and both ends are nodes."""
    length = config.length_m
    breaks = np.unique(np.concatenate([[0.0, length], [s.x_m for s in config.supports]]))
    seg = np.diff(breaks)
    if config.n_elements < seg.size:
        msg = (f'bridge.n_elements={config.n_elements} is fewer than the {seg.size} '
               'segments between supports; use at least one element per segment')
        raise ConfigError(msg)
    share = seg / length * config.n_elements
    counts = np.maximum(1, np.floor(share).astype(int))
    while counts.sum() < config.n_elements:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > config.n_elements:
        idx = np.where(counts > 1)[0]
        counts[idx[np.argmin((share - counts)[idx])]] -= 1
    parts = [np.linspace(a, b, c + 1)[:-1] for a, b, c in zip(breaks[:-1], breaks[1:], counts)]
    return np.concatenate(parts + [[length]])


class Modes(NamedTuple):
    """
    Undamped modes of a beam model.

    ``frequencies_hz`` (n,), ``omega_rad_s`` (n,), ``shapes`` (n_dof, n) mass-normalised
    (``shapes.T @ M @ shapes = I``) over all DOFs (zeros at constrained ones), signed so
    that the first clearly non-zero nodal displacement from the entry is positive.
    """

    frequencies_hz: np.ndarray
    omega_rad_s: np.ndarray
    shapes: np.ndarray
    nodes_x_m: np.ndarray

    @property
    def nodal_shapes(self):
        """Vertical displacement of each mode at the nodes, shape (n_nodes, n)."""
        return self.shapes[0::2, :]

    def shapes_at(self, x_m):
        """Mode shapes at chainages ``x_m`` by Hermite interpolation, shape x.shape + (n,)."""
        dofs, values = shape_functions(self.nodes_x_m, x_m)
        return np.einsum('...k,...kn->...n', values, self.shapes[dofs, :])


class BeamModel:
    """
    Finite element model of a :class:`BeamConfig`.

    Attributes
    ----------
    config : BeamConfig
    nodes_x_m : ndarray (n_nodes,)
    n_dof : int
        Number of DOFs before constraints (2 per node).
    free_dofs, fixed_dofs : ndarray of int
        DOFs left free and those held by pinned/fixed supports.
    stiffness, mass, damping : ndarray (n_dof, n_dof)
        Full matrices (spring supports included in ``stiffness``).
    stiffness_free, mass_free, damping_free : ndarray (n_free, n_free)
        Reduced matrices over the free DOFs.
    rayleigh_alpha, rayleigh_beta : float
        Coefficients of ``C = alpha M + beta K`` (0 without damping).

    """

    def __init__(self, config):
        if not isinstance(config, BeamConfig):
            config = BeamConfig.from_dict(config)
        self.config = config
        self.nodes_x_m = mesh_nodes(config)
        n_nodes = self.nodes_x_m.size
        self.n_dof = 2 * n_nodes
        ei = config.flexural_rigidity_n_m2
        k_full = np.zeros((self.n_dof, self.n_dof))
        m_full = np.zeros((self.n_dof, self.n_dof))
        for e, h in enumerate(np.diff(self.nodes_x_m)):
            ke, me = element_matrices(h, ei, config.mass_per_length_kg_m)
            sl = slice(2 * e, 2 * e + 4)
            k_full[sl, sl] += ke
            m_full[sl, sl] += me
        self._stiffness_beam = k_full.copy()
        fixed = []
        self.support_nodes = np.array(
            [int(np.argmin(np.abs(self.nodes_x_m - s.x_m))) for s in config.supports], int)
        for s, node in zip(config.supports, self.support_nodes):
            if s.kind in ('pinned', 'fixed'):
                fixed.append(2 * node)
            if s.kind == 'fixed':
                fixed.append(2 * node + 1)
            if s.kind == 'spring':
                k_full[2 * node, 2 * node] += s.stiffness_n_m
        self.fixed_dofs = np.array(sorted(fixed), int)
        self.free_dofs = np.setdiff1d(np.arange(self.n_dof), self.fixed_dofs)
        self.stiffness = k_full
        self.mass = m_full
        ix = np.ix_(self.free_dofs, self.free_dofs)
        self.stiffness_free = k_full[ix]
        self.mass_free = m_full[ix]
        # Rigid-body motions w = a + b x are held iff the restraint rows span (a, b).
        rows = [[1.0, s.x_m / config.length_m] for s in config.supports]
        rows += [[0.0, 1.0] for s in config.supports if s.kind == 'fixed']
        singular = np.linalg.matrix_rank(np.array(rows), tol=1e-9) < 2
        if singular:
            msg = (f'the supports {[s.to_dict() for s in config.supports]!r} leave a '
                   'rigid-body motion free (stiffness matrix is singular)')
            raise ModelError(msg)
        self.rayleigh_alpha = 0.0
        self.rayleigh_beta = 0.0
        if config.damping is not None:
            i, j = config.damping.modes
            modes = self.modes(max(i, j))
            self.rayleigh_alpha, self.rayleigh_beta = config.damping.coefficients(
                modes.omega_rad_s[i - 1], modes.omega_rad_s[j - 1])
        self.damping = self.rayleigh_alpha * m_full + self.rayleigh_beta * k_full
        self.damping_free = self.damping[ix]
        # Map full DOF -> free DOF index (-1 for a constrained DOF).
        self.free_index = -np.ones(self.n_dof, np.int64)
        self.free_index[self.free_dofs] = np.arange(self.free_dofs.size)

    @property
    def n_free(self):
        """Return the number of free DOFs."""
        return int(self.free_dofs.size)

    def shape_functions(self, x_m):
        """Hermite shape functions at ``x_m`` (see :func:`shape_functions`)."""
        return shape_functions(self.nodes_x_m, x_m)

    def expand(self, u_free):
        """Full-DOF vector(s) from free-DOF values (last axis), zeros at constrained DOFs."""
        u_free = np.asarray(u_free, float)
        out = np.zeros(u_free.shape[:-1] + (self.n_dof,))
        out[..., self.free_dofs] = u_free
        return out

    def modes(self, n_modes):
        """Return the lowest ``n_modes`` undamped modes as :class:`Modes`."""
        n_modes = check_number('n_modes', n_modes, low=1, high=self.n_free, integer=True)
        lam, vec = scipy.linalg.eigh(self.stiffness_free, self.mass_free,
                                     subset_by_index=[0, n_modes - 1])
        shapes = self.expand(vec.T).T
        w = shapes[0::2, :]
        for j in range(n_modes):
            col = w[:, j]
            first = np.flatnonzero(np.abs(col) > 1e-3 * np.abs(col).max())[0]
            if col[first] < 0:
                shapes[:, j] *= -1.0
        omega = np.sqrt(np.maximum(lam, 0.0))
        return Modes(omega / (2 * np.pi), omega, shapes, self.nodes_x_m.copy())

    def point_load(self, x_m, force_n):
        """Full-DOF load vector of vertical point forces ``force_n`` (N, up) at ``x_m``."""
        dofs, values = shape_functions(self.nodes_x_m, np.atleast_1d(x_m))
        f = np.zeros(self.n_dof)
        np.add.at(f, dofs.ravel(), (values * np.atleast_1d(force_n)[:, None]).ravel())
        return f

    def static_response(self, f_full):
        """Return the static displacement (full DOFs) under the load vector ``f_full``."""
        u = np.linalg.solve(self.stiffness_free, np.asarray(f_full, float)[self.free_dofs])
        return self.expand(u)

    def reactions(self, u_full, f_full):
        """Vertical reaction (N, upward on the beam) of each support under a static load."""
        r_dof = self._stiffness_beam @ u_full - f_full
        out = []
        for s, node in zip(self.config.supports, self.support_nodes):
            if s.kind == 'spring':
                out.append(-s.stiffness_n_m * u_full[2 * node])
            else:
                out.append(r_dof[2 * node])
        return np.array(out)

    def banded(self, matrix_free):
        """Lower banded storage ``ab[k, j] = A[j + k, j]`` (k = 0..3) of a free-DOF matrix."""
        n = matrix_free.shape[0]
        ab = np.zeros((4, n))
        for k in range(4):
            ab[k, :n - k] = np.diagonal(matrix_free, -k)
        return ab
