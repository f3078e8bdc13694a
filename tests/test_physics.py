"""The paper's trends (docs/model.md §8) and the Voigt-Reuss bounds, on a small seeded sample.

Widths are the standard deviation of sigma_yy over the non-void nodes, normalized by its
mean (the normalization by F_top / W differs by a constant factor per lattice).
"""

import math

import numpy as np
import pytest

from lemsim.lattice import MATRIX, PARTICLE, LatticeParams, build_lattice
from lemsim.packing import make_packing
from lemsim.params import PackingParams, SolveParams
from lemsim.run import run

RHO = (0.05, 0.12, "max")  # the thinnest bridges at 10 nodes per diameter, up to full pores


@pytest.fixture(scope="module")
def lattices():
    p = make_packing(PackingParams(n_particles=200, seed=1))
    return {
        rho: build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=10, rho_m=rho))
        for rho in RHO
    }


def width(lattice, **kw) -> float:
    r = run(lattice, SolveParams(**kw))
    s = r.stress[lattice.node_phase != 0, 1]
    s = s / s.mean()
    return float(s.std())


@pytest.fixture(scope="module")
def widths_rho(lattices):
    return {
        (rho, loading): width(lattices[rho], loading=loading, kp_over_km=25.0)
        for rho in RHO
        for loading in ("tension", "compression")
    }


def test_tension_narrows_as_the_matrix_fills_the_pores(widths_rho):
    t = [widths_rho[rho, "tension"] for rho in RHO]
    assert t[0] > t[1] > t[2]
    assert t[2] < 0.7 * t[0]


def test_compression_barely_depends_on_the_matrix_fraction(widths_rho):
    t = [widths_rho[rho, "tension"] for rho in RHO]
    c = [widths_rho[rho, "compression"] for rho in RHO]
    change_c = (max(c) - min(c)) / max(c)
    change_t = (max(t) - min(t)) / max(t)
    assert change_c < 0.5 * change_t


def test_compression_is_broader_than_tension_once_bridges_are_thick(widths_rho):
    # The paper states it at rho_m ~ 0; our model reproduces it from rho_m ~ 0.06 up, and
    # at the thinnest bridges tension is slightly broader (docs/reproduction notes).
    for rho in RHO[1:]:
        assert widths_rho[rho, "compression"] > 1.1 * widths_rho[rho, "tension"]


def test_compression_broadens_with_particle_stiffness_tension_much_less(lattices):
    lat = lattices[0.12]
    kps = (1.0, 5.0, 25.0)
    c = [width(lat, loading="compression", kp_over_km=kp) for kp in kps]
    t = [width(lat, loading="tension", kp_over_km=kp) for kp in kps]
    assert c[0] < c[1] < c[2]
    assert (c[2] - c[0]) / c[0] > 2.0 * (t[2] - t[0]) / t[0]


@pytest.mark.parametrize("rho", RHO)
@pytest.mark.parametrize("kp", [1.0, 5.0, 25.0])
def test_effective_modulus_within_voigt_and_reuss_bounds(lattices, rho, kp):
    lat = lattices[rho]
    n = lat.node_phase.size
    phi_p = np.sum(lat.node_phase == PARTICLE) / n
    phi_m = np.sum(lat.node_phase == MATRIX) / n
    e_p, e_m = 2 * kp / math.sqrt(3), 2 / math.sqrt(3)  # homogeneous triangular lattices
    voigt = phi_p * e_p + phi_m * e_m
    bilateral = run(lat, SolveParams(kp_over_km=kp, contact_law="bilateral"))
    unilateral = run(lat, SolveParams(kp_over_km=kp, loading="compression"))
    assert 0 < unilateral.effective_modulus <= bilateral.effective_modulus <= voigt
    if rho == "max":  # no void: the Reuss bound is not trivially zero
        reuss = 1.0 / (phi_p / e_p + phi_m / e_m)
        # 1 % for the free lateral edges (the homogeneous kp = 1 case is 0.15 % low).
        assert bilateral.effective_modulus >= 0.99 * reuss


def test_large_stresses_broader_in_compression_at_the_thinnest_bridges(packing_500):
    # The paper's Fig. 3 claim, at its resolution (20 nodes per diameter, rho_m = 0.02,
    # k_p = 25 k_m): more nodes carry large stresses (above 3 sigma_bar) in compression.
    # It holds for the tail, not for the standard deviation, which tension's weak and
    # negative bridge stresses make about as large (docs/reproduction.md).
    p = packing_500
    lat = build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=20, rho_m=0.02))
    tail = {}
    for loading in ("tension", "compression"):
        r = run(lat, SolveParams(loading=loading, kp_over_km=25.0))
        s = r.stress[:, 1] / r.stress[:, 1].mean()
        tail[loading] = float(np.mean(s[lat.node_phase != 0] > 3.0))
    assert tail["compression"] > 1.05 * tail["tension"]
