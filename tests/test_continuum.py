"""The 3D lattice against continuum finite elements: a composite's modulus.

Eight separate spheres (radius 0.36 d̄) fill a 2 d̄ cube with matrix around them, loaded
along z between frictionless platens, the lateral faces free. The continuum is linear
elasticity on P1 tetrahedra (scikit-fem), with the lattice's own isotropic moduli in each
phase (E = 5 k / (2 sqrt 2), nu = 1/4; docs/model.md, "Three dimensions").
"""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import skfem

from lemsim.lattice import MATRIX, PARTICLE, bond_classes, cross_section
from lemsim.linear import Factorization
from lemsim.params import SolveParams
from lemsim.solver import solve

SIZE = 2.0
RADIUS = 0.36
CENTRES = np.array([[x, y, z] for x in (0.5, 1.5) for y in (0.5, 1.5) for z in (0.5, 1.5)])
NU = 0.25


def nearest_sphere(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Whether each of ``points`` ``(n, 3)`` lies inside a sphere, and its nearest sphere."""
    d = np.linalg.norm(points[:, None, :] - CENTRES[None], axis=2)
    nearest = d.argmin(axis=1)
    return d[np.arange(len(d)), nearest] < radius, nearest


def lattice_modulus(nodes_per_diameter: int, kp: float) -> tuple[float, float]:
    """The composite's modulus over the all-matrix block's, and its particle-node share.

    Both blocks have the same box and spacing, so the free faces' skin (the homogeneous
    block is 0.8 a / W softer than E, W its width) divides out: the continuum has none.
    """
    from test_fcc import block

    a = 1.0 / nodes_per_diameter
    lat = block((SIZE, SIZE, SIZE), a)
    pos = lat.positions
    inside, grain = nearest_sphere(pos, RADIUS)
    moduli = []
    for phase, part in ((np.where(inside, PARTICLE, MATRIX), np.where(inside, grain, -1)),
                        (np.full(pos.shape[0], MATRIX), np.full(pos.shape[0], -1))):  # fmt: skip
        phase = phase.astype(np.int8)
        one = dataclasses.replace(
            lat, node_phase=phase, node_particle=part,
            bond_class=bond_classes(phase, part, lat.bond_i, lat.bond_j),
        )  # fmt: skip
        sol = solve(one, SolveParams(kp_over_km=kp, loading="tension", contact_law="bilateral"))
        moduli.append(sol.f_top / cross_section(lat.shape, a, lat.size) / sol.strain)
    return moduli[0] / moduli[1], float(inside.mean())


def continuum_modulus(cells: int, kp: float, radius: float) -> float:
    """The composite's modulus over the matrix's, P1 tetrahedra on ``cells``^3 cubes.

    Each element's modulus is the harmonic mean over its quadrature points' phases (the
    interface cuts elements; the arithmetic mean converges more slowly, from above).
    """
    from skfem.helpers import ddot, sym_grad, trace

    mesh = skfem.MeshTet.init_tensor(*[np.linspace(0.0, SIZE, cells + 1)] * 3)
    points = np.asarray(skfem.Basis(mesh, skfem.ElementTetP1(), intorder=4).global_coordinates())
    share = nearest_sphere(points.reshape(3, -1).T, radius)[0].reshape(points.shape[1:]).mean(1)
    scale = 1.0 / (share / kp + (1.0 - share))
    basis = skfem.Basis(mesh, skfem.ElementVector(skfem.ElementTetP1()), intorder=1)
    lam, mu = NU / ((1 + NU) * (1 - 2 * NU)), 1.0 / (2 * (1 + NU))  # E_m = 1

    @skfem.BilinearForm
    def elasticity(u, v, w):
        eu, ev = sym_grad(u), sym_grad(v)
        return w.s * (2.0 * mu * ddot(eu, ev) + lam * trace(eu) * trace(ev))

    k = elasticity.assemble(basis, s=scale[:, None]).tocsr()
    z = mesh.p[2]
    bottom, top = np.flatnonzero(np.isclose(z, 0.0)), np.flatnonzero(np.isclose(z, SIZE))
    dof = basis.nodal_dofs
    corner = bottom[np.argmin(np.linalg.norm(mesh.p[:, bottom], axis=0))]
    edge = bottom[np.argmin(np.linalg.norm(mesh.p[:, bottom] - [[SIZE], [0.0], [0.0]], axis=0))]
    fixed = np.unique(np.concatenate([dof[2, bottom], dof[2, top], dof[:2, corner],
                                      dof[1, [edge]]]))  # fmt: skip
    strain = 1e-3
    u = np.zeros(k.shape[0])
    u[dof[2, top]] = strain * SIZE
    free = np.setdiff1d(np.arange(k.shape[0]), fixed)
    rows = k[free]
    upper = sp.triu(rows[:, free], format="csr")
    solver = Factorization(upper, "direct")
    solver.factor(upper.data)
    u[free] = solver.solve(-(rows[:, fixed] @ u[fixed]))
    force = (k @ u)[dof[2, top]].sum()
    return force / SIZE**2 / strain


@pytest.mark.parametrize("nodes_per_diameter", [8, 10])
def test_spheres_in_matrix_have_the_continuum_modulus(nodes_per_diameter):
    # k_p = 5 k_m. The lattice resolves a sphere's volume to a few per cent at these
    # spacings (node shares 0.191 and 0.182 against 0.195), so the continuum's spheres
    # have the lattice's volume. The continuum is extrapolated to h -> 0 (first order) from
    # h = 1/8 and 1/12 d̄. Measured: within 0.4 % at k_p = 2, 5 and 10 and 8-12 nodes per
    # diameter, 0.5-2.1 % at 6 (docs/reproduction.md, "Beyond the paper: three
    # dimensions").
    kp = 5.0
    lattice, share = lattice_modulus(nodes_per_diameter, kp)
    exact = 4.0 / 3.0 * np.pi * RADIUS**3  # the spheres' share of the cube
    radius = RADIUS * (share / exact) ** (1.0 / 3.0)
    coarse, fine = (continuum_modulus(cells, kp, radius) for cells in (16, 24))
    continuum = fine + (fine - coarse) * (1 / 24) / (1 / 16 - 1 / 24)
    assert abs(coarse / fine - 1.0) < 0.02  # the mesh sequence is converging
    assert lattice == pytest.approx(continuum, rel=0.02)
