"""The nonlocal fracture criterion: the averaging operator, and objectivity at a notch."""

import dataclasses
import math

import numpy as np
import pytest
from test_solver import homogeneous_lattice

from lemsim.averaging import averaged, averaging_weights, bond_orientation
from lemsim.fracture import fracture
from lemsim.lattice import BOND_M, BOND_P
from lemsim.params import FractureParams, SolveParams

STRONG = 1.0  # a threshold no bond of these samples reaches


def test_bond_orientations_are_the_three_lattice_directions():
    lat = homogeneous_lattice(4.0, 4.0, 0.25)
    o = bond_orientation(lat)
    dx = lat.node_x[lat.bond_j] - lat.node_x[lat.bond_i]
    dy = lat.node_y[lat.bond_j] - lat.node_y[lat.bond_i]
    assert np.all(o[np.isclose(dy, 0.0)] == 0)
    assert np.all(o[(dy > 0) & (dx > 0)] == 1)
    assert np.all(o[(dy > 0) & (dx < 0)] == 2)
    assert np.bincount(o).min() > 0.3 * o.size  # about a third each


def test_weights_are_the_bell_function_on_the_same_orientation_neighbours():
    lat = homogeneous_lattice(6.0, 6.0, 0.25)
    a = lat.spacing
    assert (averaging_weights(lat, a) != averaging_weights(lat, 0.0)).nnz == 0
    w = averaging_weights(lat, 2.5 * a)
    assert (w != w.T).nnz == 0
    assert np.allclose(w.diagonal(), 1.0)
    # Midpoints of one orientation form a triangular lattice of spacing a: 1 + 6 + 6 + 6
    # of them lie closer than 2.5 a (at 0, a, sqrt(3) a and 2 a), with weights
    # (1 - r^2 / l^2)^2.
    xm = 0.5 * (lat.node_x[lat.bond_i] + lat.node_x[lat.bond_j])
    ym = 0.5 * (lat.node_y[lat.bond_i] + lat.node_y[lat.bond_j])
    inner = (xm > 1.5) & (xm < 4.5) & (ym > 1.5) & (ym < 4.0)
    rows = w[np.flatnonzero(inner)]
    assert np.all(np.diff(rows.indptr) == 19)
    bell = [(1 - (r / 2.5) ** 2) ** 2 for r in (0.0, 1.0, math.sqrt(3.0), 2.0)]
    expected = np.sort(np.repeat(bell, [1, 6, 6, 6]))
    for k in range(rows.shape[0]):
        assert np.allclose(np.sort(rows.data[rows.indptr[k] : rows.indptr[k + 1]]), expected)


def test_the_average_keeps_uniform_and_linear_fields_per_orientation():
    # Normalized weights keep a uniform field of each orientation exactly; symmetric bell
    # weights on a symmetric neighbourhood keep a linear one wherever the disk lies inside
    # the sample (at the edges the disk is cut and the mean shifts inward).
    lat = homogeneous_lattice(6.0, 6.0, 0.25)
    ell = 0.8
    w = averaging_weights(lat, ell)
    o = bond_orientation(lat)
    field = np.array([1.0, -2.0, 3.0])[o]
    assert np.allclose(averaged(w, field), field, rtol=1e-14)
    xm = 0.5 * (lat.node_x[lat.bond_i] + lat.node_x[lat.bond_j])
    ym = 0.5 * (lat.node_y[lat.bond_i] + lat.node_y[lat.bond_j])
    linear = field + 0.3 * xm - 0.7 * ym
    out = averaged(w, linear)
    inside = (xm > ell) & (xm < xm.max() - ell) & (ym > ell) & (ym < ym.max() - ell)
    assert inside.sum() > 0.4 * o.size
    assert np.allclose(out[inside], linear[inside], rtol=0, atol=1e-12)
    # At the lower edge the disk keeps only the bonds above, where this field is lower.
    bottom = (ym < 0.5 * ell) & (xm > ell) & (xm < xm.max() - ell)
    assert bottom.sum() > 10 and np.all(out[bottom] < linear[bottom] - 0.01)


def test_the_intact_average_skips_broken_bonds_whatever_they_hold():
    lat = homogeneous_lattice(6.0, 6.0, 0.25)
    w = averaging_weights(lat, 0.8)
    o = bond_orientation(lat)
    field = np.array([1.0, -2.0, 3.0])[o]
    rng = np.random.default_rng(4)
    intact = rng.random(o.size) > 0.3
    noisy = np.where(intact, field, rng.normal(size=o.size) * 100)  # broken bonds' values
    out = averaged(w, noisy, intact)
    assert np.allclose(out[intact], field[intact], rtol=1e-14)
    assert np.all(out[~intact] == 0.0)
    assert not np.allclose(averaged(w, noisy)[intact], field[intact])  # "all" counts them


def notched(spacing: float, size: float = 8.0, notch: float = 2.0):
    """A homogeneous square with an edge notch of length ``notch`` at mid-height.

    The bonds crossing the notch line are removed; bonds within four spacings of the
    platens and of the far edge get a threshold no bond reaches, so that the first break is
    at the notch tip.
    """
    lat = homogeneous_lattice(size, size, spacing)
    rows = np.unique(lat.node_y)
    h = rows[rows.size // 2] + 0.5 * (rows[1] - rows[0])
    yi, yj = lat.node_y[lat.bond_i], lat.node_y[lat.bond_j]
    xm = 0.5 * (lat.node_x[lat.bond_i] + lat.node_x[lat.bond_j])
    ym = 0.5 * (yi + yj)
    keep = ~((np.minimum(yi, yj) < h) & (np.maximum(yi, yj) > h) & (xm < notch))
    margin = 4 * spacing
    edge = (ym < margin) | (ym > rows[-1] - margin) | (xm > size - margin)
    cls = np.where(edge, BOND_P, BOND_M).astype(np.int8)
    return dataclasses.replace(lat, bond_i=lat.bond_i[keep], bond_j=lat.bond_j[keep],
                               bond_class=cls[keep])  # fmt: skip


def first_break_stress(spacing: float, critical_distance: float) -> float:
    params = SolveParams(loading="tension", contact_law="bilateral", kp_over_km=1.0)
    fp = FractureParams(tension_p=STRONG, compression_p=STRONG, max_events=1,
                        critical_distance=critical_distance)  # fmt: skip
    return float(fracture(notched(spacing), params, fp).stress[0])


def test_a_notch_weakens_a_local_lattice_like_the_root_of_the_spacing_not_a_nonlocal_one():
    # Linear elastic fracture mechanics: at a sharp notch the bond next to the tip carries
    # K / sqrt(2 pi r) at r ~ a, so under the local criterion the load of the first break
    # scales like sqrt(a): it falls by 1/sqrt(2) each time the spacing is halved. Averaged
    # over a critical distance l >> a the tip field gives a load independent of a.
    local = [first_break_stress(a, 0.0) for a in (0.2, 0.1, 0.05)]
    ratios = np.array(local[1:]) / np.array(local[:-1])
    assert ratios == pytest.approx(1 / math.sqrt(2.0), rel=0.03)
    nonlocal_ = [first_break_stress(a, 0.4) for a in (0.2, 0.1, 0.05)]
    steps = np.abs(np.array(nonlocal_[1:]) / np.array(nonlocal_[:-1]) - 1.0)
    assert steps[-1] < 0.04
    assert steps[-1] < steps[0]
    # And the averaged criterion is what was met: the stress is a multiple of the local one.
    assert nonlocal_[-1] > 2.5 * local[-1]


@pytest.mark.parametrize("average_over", ["intact", "all"])
def test_each_event_breaks_the_bond_a_dense_average_of_the_last_equilibrium_picks(
    average_over,
):
    # An independent average: dense distances between every pair of bonds, orientation from
    # the bond vector's slope, the same class; broken bonds left out ("intact") or counted
    # with the force they would carry intact, k times their elongation ("all"). The next
    # break and its load factor must be those of the fracture loop (a k-d tree and the
    # lattice's orientations).
    lat = homogeneous_lattice(3.0, 3.0, 0.25)
    rng = np.random.default_rng(7)
    cls = np.where(rng.random(lat.bond_i.size) < 0.5, BOND_M, BOND_P).astype(np.int8)
    lat = dataclasses.replace(lat, bond_class=cls)
    params = SolveParams(loading="tension", contact_law="bilateral", kp_over_km=1.0)
    ell = 0.6
    fp = FractureParams(tension_m=1e-3, tension_p=1.5e-3, max_events=12, critical_distance=ell,
                        average_over=average_over)  # fmt: skip
    dx = lat.node_x[lat.bond_j] - lat.node_x[lat.bond_i]
    dy = lat.node_y[lat.bond_j] - lat.node_y[lat.bond_i]
    slope = np.where(np.abs(dy) < 1e-9, 0, np.where(dx * dy > 0, 1, 2))
    xm = 0.5 * (lat.node_x[lat.bond_i] + lat.node_x[lat.bond_j])
    ym = 0.5 * (lat.node_y[lat.bond_i] + lat.node_y[lat.bond_j])
    r = np.hypot(xm[:, None] - xm[None, :], ym[:, None] - ym[None, :])
    same = (slope[:, None] == slope[None, :]) & (cls[:, None] == cls[None, :])
    w = np.where(same & (r < ell), (1 - (r / ell) ** 2) ** 2, 0.0)
    t, _ = fp.thresholds()
    f_t = t[cls] * params.k_m * lat.spacing
    k = params.class_stiffness()[cls]
    picks, counted = [], []

    def check(event, force, broken, elongation, stiffness):
        if average_over == "intact":
            alive = ~broken
            mean = (w @ (force * alive)) / (w @ alive)
        else:
            would = np.where(broken, k * elongation, force)
            mean = (w @ would) / w.sum(axis=1)
            # Broken bonds open: their would-be force is not zero.
            counted.append(np.abs(would[broken]).min() if broken.any() else np.inf)
        ratio = np.where(broken, 0.0, mean / f_t)
        picks.append((int(np.argmax(ratio)), 1.0 / ratio.max()))

    result = fracture(lat, params, fp, callback=check)
    assert result.bond.size >= 8
    assert [b for b, _ in picks[:-1]] == result.bond[1:].tolist()
    assert np.allclose([lam for _, lam in picks[:-1]], result.load_factor[1:], rtol=1e-9)
    if average_over == "all":
        assert min(counted) > 0.1 * f_t.min()
