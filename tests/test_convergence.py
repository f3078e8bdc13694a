"""Resolution convergence: the study's arithmetic and the convergence of the model itself."""

import numpy as np
import pytest
import xarray as xr

from lemsim import convergence as lconv
from lemsim.contract import validate
from lemsim.lattice import build_lattice
from lemsim.packing import make_packing
from lemsim.params import LatticeParams, PackingParams, SolveParams
from lemsim.run import run

LADDER = np.array([10, 14, 20, 28, 40])


@pytest.mark.parametrize(
    ("limit", "c", "p"), [(3.0, 2.0, 1.5), (10.0, -4.0, 0.7), (-1.0, 5.0, 2.0)]
)
def test_extrapolation_recovers_an_exact_power_law(limit, c, p):
    v = limit + c * (1.0 / LADDER) ** p
    got, order = lconv.extrapolate(LADDER, v)
    assert got == pytest.approx(limit, rel=1e-9, abs=1e-12)
    assert order == pytest.approx(p, rel=1e-9)
    # NaN at the coarse end (a run missing from the ladder) changes nothing.
    v2 = v.copy()
    v2[0] = np.nan
    assert lconv.extrapolate(LADDER, v2)[0] == pytest.approx(limit, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(
    "values",
    [
        [1.0, 2.0, 3.0, 2.5, 3.0],  # not monotone over the last three
        [1.0, 2.0, 3.0, 4.0, 5.5],  # growing steps: no limit in this form
        [1.0, 1.0, 1.0, 2.0, 2.0],  # a zero step
        list(1.0 + (1.0 / LADDER) ** 0.2),  # too slow an order to tell from a divergence
        [np.nan, np.nan, np.nan, 1.0, 2.0],  # two points
    ],
)
def test_no_extrapolation_where_the_trend_has_no_limit(values):
    assert np.isnan(lconv.extrapolate(LADDER, np.array(values))).all()


def test_last_change_is_relative_to_the_previous_resolution():
    assert lconv.last_change(np.array([1.0, 2.0, 4.0, 5.0])) == pytest.approx(0.25)
    assert lconv.last_change(np.array([1.0, -2.0, np.nan, -1.0])) == pytest.approx(0.5)
    assert np.isnan(lconv.last_change(np.array([np.nan, 3.0])))


def _summary(nd, gap, seed, modulus, width):
    grid = {"rho_m": ["0.05"], "kp_over_km": [25.0], "loading": ["tension"], "seed": [seed]}
    shape = (1, 1, 1, 1)
    ds = xr.Dataset(
        {
            "effective_modulus": (tuple(grid), np.full(shape, modulus)),
            "moment_sigma_yy": (
                (*grid, "node_class", "moment"),
                np.broadcast_to([1.0, width, 0.5, 0.02], (*shape, 1, 4)).copy(),
            ),
        },
        coords={
            **grid,
            "node_class": ["all"],
            "moment": ["mean", "std", "skewness", "fraction_above_3"],
        },  # fmt: skip
    )
    ds.attrs.update(nodes_per_diameter=nd, contact_gap=gap)
    return ds


def test_assemble_gives_seed_statistics_changes_and_limits_on_the_ladder():
    entries = []
    for gap in (0.0, 0.05):
        for seed in (1, 2):
            for nd in LADDER[::-1]:  # any order in
                e = 4.0 - 3.0 * (1.0 / nd) ** 1.0 + 0.1 * seed + gap
                entries.append(lconv.stress_entry(_summary(int(nd), gap, seed, e, 0.8), "s.nc"))
    ds = lconv.assemble(entries, [], [])
    validate(ds, "convergence", "convergence.nc")
    np.testing.assert_array_equal(ds["nodes_per_diameter"].values, LADDER)
    mean = ds["effective_modulus_seed_mean"].sel(contact_gap=0.05).squeeze()
    np.testing.assert_allclose(mean.values, 4.0 - 3.0 / LADDER + 0.15 + 0.05, rtol=1e-12)
    std = ds["effective_modulus_seed_std"].squeeze()
    np.testing.assert_allclose(std.values, 0.1 / np.sqrt(2), rtol=1e-9)
    limit = ds["effective_modulus_limit"].squeeze().values
    np.testing.assert_allclose(limit, [4.15, 4.20], rtol=1e-9)
    change = ds["effective_modulus_last_change"].sel(contact_gap=0.0).squeeze()
    assert float(change) == pytest.approx((3 / 28 - 3 / 40) / (4.15 - 3 / 28), rel=1e-9)
    assert np.isnan(ds["sigma_yy_width_limit"]).all()  # constant: no steps to fit
    assert float(ds["sigma_yy_width_last_change"].max()) == 0.0


def _fracture(nd, teeth, **law):
    """A fracture entry of one seed, the saw-tooth's crack law as its attributes."""
    coords = {"contact_gap": [0.05], "nodes_per_diameter": [nd], "critical_distance": [0.0],
              "teeth": [teeth], "rho_m": ["0.12"], "tension_pm": [5e-4],
              "loading": ["tension"], "seed": [1]}  # fmt: skip
    value = np.full((1,) * len(coords), 1e-4 * (2.0 - 1.0 / nd))
    return xr.Dataset({"fracture_peak_stress": (tuple(coords), value)}, coords=coords, attrs=law)


def test_assemble_records_the_sawtooth_crack_law_and_refuses_two():
    strain = {"crack_opening": 0.0, "crack_strain": 6e-3}
    entries = [_fracture(nd, 5, **strain) for nd in (10, 14, 20)]
    entries += [_fracture(nd, 1) for nd in (10, 14, 20)]  # brittle: no crack law
    ds = lconv.assemble([], entries, [])
    validate(ds, "convergence", "convergence.nc")
    assert ds.attrs["fracture_crack_strain"] == 6e-3 and ds.attrs["fracture_crack_opening"] == 0
    assert ds.attrs["fracture_tooth_spacing"] == "uniform"  # older runs do not record it
    assert "fracture_crack_strain" not in lconv.assemble([], entries[3:], []).attrs
    geometric = [_fracture(nd, 5, **strain, tooth_spacing="geometric") for nd in (10, 14, 20)]
    assert lconv.assemble([], geometric, []).attrs["fracture_tooth_spacing"] == "geometric"
    with pytest.raises(ValueError, match=r"tooth_spacing 'geometric'; .*tooth_spacing 'uniform'"):
        lconv.assemble([], [*geometric[:2], entries[2]], [])
    entries[1] = _fracture(14, 5, crack_opening=3e-4, crack_strain=0.0)
    with pytest.raises(
        ValueError,
        match=r"differ in their crack law \(crack_opening 0\.0, "
        r"crack_strain 0\.006, tooth_spacing 'uniform'; crack_opening 0\.0003, crack_strain 0\.0",
    ):
        lconv.assemble([], entries, [])


def test_assemble_refuses_one_resolution_and_files_without_the_ladder():
    one = [lconv.stress_entry(_summary(10, 0.0, 1, 1.0, 0.8))]
    with pytest.raises(ValueError, match="at least 2 resolutions"):
        lconv.assemble(one, [], [])
    bare = _summary(10, 0.0, 1, 1.0, 0.8)
    del bare.attrs["contact_gap"]
    with pytest.raises(ValueError, match="x.nc: lacks the attribute 'contact_gap'"):
        lconv.stress_entry(bare, "x.nc")


# The model's own convergence on a small seeded sample (docs/reproduction.md, "Resolution
# convergence", has the 200-disk and 500-disk figures).


@pytest.fixture(scope="module")
def sample():
    return make_packing(PackingParams(n_particles=100, seed=4))


def _observables(pk, nd, loading, contact_gap=0.0, rho_m=0.05):
    lat = build_lattice(pk.x, pk.radius, pk.box, LatticeParams(nodes_per_diameter=nd,
                        rho_m=rho_m, contact_gap=contact_gap))  # fmt: skip
    r = run(lat, SolveParams(loading=loading, kp_over_km=25.0))
    s = r.stress[:, 1]
    z = s[lat.node_phase != 0] / s.mean()
    return r.effective_modulus, float(z.std())


def test_compression_has_converged_by_20_nodes_per_diameter(sample):
    e10, w10 = _observables(sample, 10, "compression")
    e20, w20 = _observables(sample, 20, "compression")
    assert abs(w20 / w10 - 1) < 0.02
    assert abs(e20 / e10 - 1) < 0.05


def test_the_papers_matrix_makes_the_tension_modulus_grow_without_limit(sample):
    # The bridge tips reach the contact points, ever thinner as the lattice refines
    # (docs/model.md, "Contact zones"): E_eff grows like about n_d^0.4-0.5.
    e = [_observables(sample, nd, "tension")[0] for nd in (10, 20, 40)]
    assert e[1] / e[0] > 1.3 and e[2] / e[1] > 1.2


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_with_contact_zones_the_moduli_hold_under_refinement(sample, loading):
    # contact_gap = 0.05 (docs/model.md, "Contact zones"): from 28 to 40 nodes per diameter
    # the modulus moves by about 1 % on the 200-disk sample of docs/reproduction.md.
    e28, w28 = _observables(sample, 28, loading, contact_gap=0.05)
    e40, w40 = _observables(sample, 40, loading, contact_gap=0.05)
    assert abs(e40 / e28 - 1) < 0.05
    assert abs(w40 / w28 - 1) < 0.02
