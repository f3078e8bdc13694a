"""The data contract on every read: real files of the CI grid, corrupted one rule at a time.

Each case corrupts a file the pipeline wrote in the way one rule of lemsim.contract guards
against, runs the command that reads that kind of file, and checks what a user sees: exit
status 2, one line naming the file and the variable or attribute (and the first offending
index for arrays), no traceback, no output file.
"""

from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from lemsim import contract
from lemsim.cli import main
from lemsim.io import read

#: One real file of each kind in the CI grid's results, and a command that reads it.
SOURCES = {
    "packing": "packings/n100_s1.nc",
    "lattice": "lattices/n100_s1/nd8_rho_m0.05.nc",
    "run": "runs/n200_s1/nd10_rho_m0.05/tension_kp25.nc",
    "dem": "dem/n500_s1/nd8_rho_m0.05/tension.nc",
    "fracture": "fracture/n100_s1/nd8_rho_m0.05/tension_kp25_pm0.001.nc",
    "summary": "summaries/n200_s1/nd10_rho_m0.05/tension_kp25.nc",
    "study": "study.nc",
    "comparison": "dem/n500_s1/nd8_rho_m0.05/tension_kp25_comparison.nc",
    "fracture_study": "fracture_study.nc",
    "convergence": "convergence.nc",
    "grains": "gravel/grains.nc",
}
DEM_RUN = "runs/n500_s1/nd8_rho_m0.05/tension_kp25.nc"
#: The 3D corner's files (config/ci.yaml, spheres), which hold the variables named on the
#: z axis (``macro_stress_zz``, ``pdf_sigma_zz``, ``sigma_zz_width``, ...).
SOURCES_3D = {
    "grains": "ct/grains/n50_s1.nc",  # the CT corner's: a grain volume
    "run": "3d/runs/n50_s1/nd5_rho_m0.08/tension_kp25.nc",
    "summary": "3d/summaries/n50_s1/nd5_rho_m0.08/tension_kp25.nc",
    "study": "3d/study.nc",
    "convergence": "3d/convergence.nc",
}


def command(kind, path, results, out):
    """The lemsim command line that reads ``path`` as a file of ``kind``."""
    path, out = str(path), str(out)
    return {
        "packing": ["discretize", path, "--nodes-per-diameter", "4", "--out", out],
        "lattice": ["solve", path, "--out", out],
        "run": ["summarize", path, "--out", out],
        "dem": ["compare", str(results / DEM_RUN), path, "--out", out],
        "fracture": ["fracture-summary", path, "--out", out],
        "summary": ["aggregate", path, "--out", out],
        "study": ["figure", "fig4", path, "--out", out + ".png"],
        "comparison": ["figure", "forces", path, "--out", out + ".png"],
        "fracture_study": ["figure", "strength", path, "--out", out + ".png"],
        "grains": [
            "discretize",
            path,
            "--nodes-per-diameter",
            "12",
            "--width",
            "3",
            "--height",
            "3",
            "--out",
            out,
        ],  # fmt: skip
        "convergence": [
            "figure",
            "convergence",
            path,
            "--observable",
            "effective_modulus",
            "--out",
            out + ".png",
        ],
    }[kind]


@pytest.fixture(scope="module")
def results(ci_grid):
    return ci_grid / "results"


def load(results, kind, source=None):
    with xr.open_dataset(results / (source or SOURCES[kind])) as ds:
        return ds.load()


def refused(tmp_path, capsys, results, kind, ds, *names, index=None):
    """Write the corrupted ``ds``, run the command reading it; check the refusal.

    Each of ``names`` must appear in the message as given (for example ``"variable 'x'"``).
    """
    bad = tmp_path / f"corrupt_{kind}.nc"
    ds.to_netcdf(bad)
    out = tmp_path / "out.nc"
    capsys.readouterr()
    argv = command(kind, bad, results, out)
    rc = main([argv[0], "-q", *argv[1:]])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(bad) in err, err
    for name in names:
        assert name in err, (name, err)
    if index is not None:
        assert f"at index {index}" in err, err
    assert not list(tmp_path.glob("out.nc*")), "an output was written"
    return err


# --- every file lemsim writes satisfies the contract -----------------------------------


def test_every_file_of_the_ci_grid_satisfies_its_contract(results):
    files = sorted(results.rglob("*.nc"))
    kinds = set()
    for path in files:
        with xr.open_dataset(path) as ds:
            kind = ds.attrs["lemsim_kind"]
        read(path, kind)
        kinds.add(kind)
    assert kinds == set(contract.KINDS), kinds


#: What a study or convergence file derives from declared variables, by name.
DERIVED_SUFFIXES = ("_seed_mean", "_seed_std", "_last_change", "_limit", "_order")


def _declaration(kind, name):
    """The contract's declaration a variable of a ``kind`` file was written from, or None."""
    spec = contract.KINDS[kind].variables
    if name in spec:
        return spec[name]
    if kind in ("run", "fracture") and name in contract.LATTICE_VARS:  # the lattice base
        return contract.LATTICE_VARS[name]
    return None


def test_every_variable_written_is_declared_once_with_its_attributes(results):
    # Each variable of each file has one declaration in lemsim.contract, whose units, long
    # name and flags it carries (studies too, whose combining drops them); what the
    # convergence study derives (seed means, changes, limits) is named after a declared one.
    undeclared, differing = [], []
    for path in sorted(results.rglob("*.nc")):
        with xr.open_dataset(path) as ds:
            kind = ds.attrs["lemsim_kind"]
            for name, da in ds.data_vars.items():
                base = name
                if kind == "convergence":
                    base = next((name.removesuffix(s) for s in DERIVED_SUFFIXES
                                 if name.endswith(s)), name)  # fmt: skip
                var = _declaration(kind, base)
                if var is None:
                    undeclared.append(f"{path.name}: {kind} {name}")
                    continue
                if base != name:
                    continue  # derived: its own long name says from what
                want = var.in_dimension(int(ds.attrs.get("dimension", 2))).attrs()
                got = {k: da.attrs.get(k) for k in want}
                if any(not np.array_equal(np.asarray(got[k]), np.asarray(want[k])) for k in want):
                    differing.append(f"{path.name}: {kind} {name}: {got} != {want}")
    assert not undeclared, undeclared
    assert not differing, differing


# --- generic rules: one case per variable and check, derived from the contract's table ---


#: Optional variables that only a route the CI grid does not take writes, as that route
#: would write them into the CI grid's file: the labels route's grain_source_label (each
#: grain's own label in the user's image; a renumbered image keeps 1..N).
def _like(source: str):
    """A 3D variable for a 2D file: a copy of its 2D sibling ``source`` (its rules alone are
    checked: the variable check comes before the consistency rules)."""
    return lambda ds: ds[source].copy()


OTHER_ROUTES = {
    ("grains", "grain_source_label"): lambda ds: (
        "grain",
        np.arange(1, ds.sizes["grain"] + 1, dtype=np.int64),
        {"units": "1", "long_name": "the grain's label in the input image"},
    ),
    # The 3D variables (written on the sphere route; tests/test_fcc.py reads real 3D files).
    ("packing", "z"): _like("y"),
    ("lattice", "node_z"): _like("node_y"),
    **{(kind, "particle_z"): _like("particle_y") for kind in ("lattice", "run", "fracture")},
    ("run", "u_z"): _like("u_y"),
    ("fracture", "event_z"): _like("event_y"),
    # Written on the iterative path only (tests/test_fracture.py runs it).
    ("fracture", "event_cg_iterations"): _like("event_contacts_changed"),
    **{("run", f"sigma_{c}"): _like("sigma_yy") for c in ("zz", "yz", "xz")},
    **{("run", f"{v}_z"): _like(f"{v}_y") for v in ("branch", "normal")},
    **{("run", f"grain_sigma_{c}"): _like("grain_sigma_yy") for c in ("zz", "yz", "xz", "3")},
    **{("run", f"matrix_sigma_{c}"): _like("matrix_sigma_yy") for c in ("zz", "yz", "xz")},
}


def _generic_cases():
    for kind, spec in contract.KINDS.items():
        for name, var in spec.variables.items():
            if not var.optional:
                yield kind, name, "missing"
            yield kind, name, "dims"
            if var.dtype == "i":
                yield kind, name, "dtype"
            if var.dtype == "f" and var.finite and var.dims:
                yield kind, name, "finite"
            if var.positive:
                yield kind, name, "positive"
            if var.lo is not None and var.dims:
                yield kind, name, "lo"
            if var.hi is not None:
                yield kind, name, "hi"
            if var.codes is not None:
                yield kind, name, "codes"
            if var.index_of is not None:
                yield kind, name, "index"


def _corrupt(ds, name, check):
    """``ds`` with ``name`` broken by ``check``; the flat index broken, or None."""
    if check == "missing":
        return ds.drop_vars(name), None
    da = ds[name]
    if check == "dims":
        ds[name] = xr.DataArray(np.zeros(3, dtype=da.dtype), dims="wrong_dim")
        return ds, None
    if check == "dtype":
        ds[name] = da.astype(float) + 0.5
        return ds, None
    values = da.values.copy()
    flat = values.reshape(-1)
    k = flat.size // 2
    spec_var = next(v for s in contract.KINDS.values() for n, v in s.variables.items()
                    if n == name and v.dims == da.dims)  # fmt: skip
    if check == "finite":
        flat[k] = np.nan
    elif check == "positive":
        flat[k] = 0
    elif check == "lo":
        flat[k] = spec_var.lo - 1
    elif check == "hi":
        flat[k] = spec_var.hi + 1
    elif check == "codes":
        flat[k] = 7
    elif check == "index":
        flat[k] = ds.sizes[spec_var.index_of]
    ds[name] = (da.dims, values, da.attrs)
    index = np.unravel_index(k, values.shape) if values.ndim > 1 else k
    if values.ndim > 1:
        index = tuple(int(i) for i in index)
    return ds, index if values.ndim else None


@pytest.mark.parametrize(("kind", "name", "check"), list(_generic_cases()))
def test_a_variable_breaking_its_rule_is_refused_by_name(tmp_path, capsys, results, kind, name,
                                                         check):  # fmt: skip
    source = SOURCES[kind]
    three = "zz" in name or (kind, name) == ("grains", "grain_z")
    if kind in SOURCES_3D and three and (kind, name) not in OTHER_ROUTES:
        source = SOURCES_3D[kind]  # a 3D file's own variable: a 3D file of the CI grid
    ds = load(results, kind, source)
    if (kind, name) in OTHER_ROUTES:  # written on a route the CI grid does not take
        ds[name] = OTHER_ROUTES[kind, name](ds)
    # Optional variables too: the CI grid's files hold every one, so each rule is exercised.
    assert name in ds.variables, f"the {kind} file {source} lacks {name}"
    ds, index = _corrupt(ds, name, check)
    expect = {"missing": "lacks the variable", "dims": "expected dims", "dtype": "integer dtype",
              "finite": "finite values", "positive": "values > 0", "lo": "values >=",
              "hi": "values <=", "codes": "one of the codes",
              "index": "indices in [0, "}  # fmt: skip
    err = refused(tmp_path, capsys, results, kind, ds, f"variable {name!r}", index=index)
    assert expect[check] in err, err


# --- the key variables' rules, written out by hand -----------------------------------------

#: What the data contract must demand of the variables that figures and studies rest on,
#: written from their meaning (not read from lemsim.contract): dims, dtype ("f" or "i"), and
#: each bound, code set or index target. Phases: void, grain, matrix; bond classes p, m,
#: pm, pp; node classes void, grain interior, grain edge, matrix.
KEY_RULES = {
    ("packing", "radius"): {"dims": ("particle",), "dtype": "f", "positive": True},
    ("packing", "rattler"): {"dims": ("particle",), "dtype": "i", "codes": (0, 1)},
    ("lattice", "node_phase"): {"dims": ("node",), "dtype": "i", "codes": (0, 1, 2)},
    ("lattice", "node_particle"): {"dims": ("node",), "dtype": "i", "index_of": "particle",
                                   "none": True},
    ("lattice", "bond_i"): {"dims": ("bond",), "dtype": "i", "index_of": "node"},
    ("lattice", "bond_j"): {"dims": ("bond",), "dtype": "i", "index_of": "node"},
    ("lattice", "bond_class"): {"dims": ("bond",), "dtype": "i", "codes": (0, 1, 2, 3)},
    ("lattice", "particle_radius"): {"dims": ("particle",), "dtype": "f", "positive": True},
    ("run", "sigma_yy"): {"dims": ("node",), "dtype": "f"},
    ("run", "node_class"): {"dims": ("node",), "dtype": "i", "codes": (0, 1, 2, 3)},
    ("run", "bond_force"): {"dims": ("bond",), "dtype": "f"},
    ("run", "bond_active"): {"dims": ("bond",), "dtype": "i", "codes": (0, 1)},
    ("run", "contact_p"): {"dims": ("contact",), "dtype": "i", "index_of": "particle"},
    ("run", "normal_x"): {"dims": ("contact",), "dtype": "f", "lo": -1.0 - 1e-9,
                          "hi": 1.0 + 1e-9},
    ("run", "solver_residual"): {"dims": (), "dtype": "f", "lo": 0.0},
    ("fracture", "event_bond"): {"dims": ("event",), "dtype": "i", "index_of": "bond"},
    ("fracture", "bond_broken"): {"dims": ("bond",), "dtype": "i", "codes": (0, 1)},
    ("fracture", "bond_break_event"): {"dims": ("bond",), "dtype": "i", "index_of": "event",
                                       "none": True},
    ("fracture", "broken_fraction"): {"dims": ("bond_class",), "dtype": "f", "lo": 0.0,
                                      "hi": 1.0},
    ("dem", "unbalanced_force_ratio"): {"dims": (), "dtype": "f", "lo": 0.0},
    ("summary", "pdf_sigma_yy"): {"dtype": "f", "lo": 0.0},
    ("comparison", "ks_f_n"): {"dims": (), "dtype": "f", "lo": 0.0, "hi": 1.0},
    ("fracture_study", "broken_fraction"): {"dtype": "f", "lo": 0.0, "hi": 1.0},
    ("convergence", "sigma_yy_tail"): {"dtype": "f", "lo": 0.0, "hi": 1.0},
    ("grains", "label"): {"dims": ("row", "col"), "dtype": "i", "lo": 0},
    ("grains", "grain_area"): {"dims": ("grain",), "dtype": "f", "positive": True},
}  # fmt: skip


@pytest.mark.parametrize(("kind", "name"), list(KEY_RULES))
def test_the_contract_declares_the_key_rules(kind, name):
    var = contract.KINDS[kind].variables[name]
    for field, value in KEY_RULES[kind, name].items():
        assert getattr(var, field) == value, (kind, name, field, getattr(var, field))
    written = KEY_RULES[kind, name]
    for field in ("lo", "hi", "codes", "index_of"):  # and no rule the table does not state
        assert getattr(var, field) == written.get(field), (kind, name, field)
    assert var.positive == written.get("positive", False) and var.none == written.get("none", False)


def _key_cases():
    for (kind, name), rule in KEY_RULES.items():
        for check in ("positive", "lo", "hi", "codes", "index_of"):
            if check in rule and not (check == "lo" and not rule.get("dims", True)):
                yield kind, name, check


@pytest.mark.parametrize(("kind", "name", "check"), list(_key_cases()))
def test_a_key_variable_breaking_its_written_rule_is_refused(tmp_path, capsys, results, kind,
                                                             name, check):  # fmt: skip
    rule = KEY_RULES[kind, name]
    ds = load(results, kind)
    values = ds[name].values.copy()
    flat = values.reshape(-1)
    k = flat.size // 2
    step = 1 if values.dtype.kind == "i" else 0.5  # just outside, in the variable's dtype
    bad = {
        "positive": 0,
        "lo": rule.get("lo", 0) - step,
        "hi": rule.get("hi", 0) + step,
        "codes": max(rule.get("codes", (0,))) + 1,
        "index_of": ds.sizes.get(rule.get("index_of", ""), 0),
    }[check]
    flat[k] = bad
    ds[name] = (ds[name].dims, values, ds[name].attrs)
    index = np.unravel_index(k, values.shape) if values.ndim > 1 else k
    index = tuple(int(i) for i in index) if values.ndim > 1 else (k if values.ndim else None)
    refused(tmp_path, capsys, results, kind, ds, f"variable {name!r}", index=index)


# --- consistency rules: attributes against arrays, arrays against each other --------------


def _lattice_like(kind):
    """Cases of the lattice rules, which lattice, run and fracture files share."""

    def nx(ds):
        ds.attrs["nx"] += 1
        return "nx * ny"

    def width(ds):
        ds.attrs["width"] *= 1.5
        return "'width', 'height'"

    def spacing(ds):
        ds.attrs["nodes_per_diameter"] += 1
        return "'spacing'"

    def node_x(ds):
        ds["node_x"].values[5] += 0.3 * ds.attrs["spacing"]
        return "'node_x'"

    def bond_order(ds):
        ds["bond_j"].values[7] = ds["bond_i"].values[7]
        return "bond_i < bond_j"

    def bond_neighbour(ds):
        ds["bond_j"].values[7] = ds.sizes["node"] - 1
        return "a neighbour of bond_i"

    def bond_void(ds):
        end = ds["bond_j"].values[9]
        ds["node_phase"].values[end] = 0
        return "no bond ends on a void node"

    def node_particle(ds):
        node = int(np.flatnonzero(ds["node_phase"].values == 1)[3])
        ds["node_particle"].values[node] = -1
        return "'node_particle'"

    def node_bridge(ds):
        node = int(np.flatnonzero(ds["node_phase"].values == 2)[3])
        ds["node_bridge"].values[node] = [-1, -1]
        return "'node_bridge'"

    def bond_class(ds):
        k = int(np.flatnonzero(ds["bond_class"].values == 0)[4])
        ds["bond_class"].values[k] = 1
        return "'bond_class'"

    def count(ds):
        ds.attrs["n_bonds_pp"] += 1
        return "'n_bonds_pp'"

    def rho_m(ds):
        ds.attrs["rho_m"] *= 1.1
        return "'rho_m'"

    def run_bond_void(ds):  # run and fracture files hold no bond ends: a void node drops bonds
        phase = ds["node_phase"].values
        node = int(np.flatnonzero(phase == 1)[len(np.flatnonzero(phase == 1)) // 2])
        phase[node] = 0
        return "dimension 'bond'"

    rules = {"lattice rows": [nx, width, spacing], "node positions": [node_x],
             "bonds": [bond_order, bond_neighbour, bond_void],
             "classes": [node_particle, node_bridge, bond_class],
             "counts": [count, rho_m]}  # fmt: skip
    if kind in ("run", "fracture"):  # no geometry: the rules of the rebuilt bonds
        rules = {"lattice rows": [nx, width, spacing], "bonds": [run_bond_void],
                 "classes": [node_particle], "counts": [count, rho_m]}  # fmt: skip
    return [(kind, rule, f) for rule, cases in rules.items() for f in cases]


def _others():
    def packing_nan(ds):  # a centre x[3] that is NaN
        ds["x"].values[3] = np.nan
        return "'x'"

    def packing_box(ds):
        ds["x"].values[3] = ds.attrs["width"] + 0.5
        return "inside the periodic box"

    def packing_phi(ds):
        ds.attrs["solid_fraction"] = 0.5
        return "'solid_fraction'"

    def packing_rattlers(ds):
        ds.attrs["n_rattlers"] += 2
        return "'n_rattlers'"

    def packing_param(ds):
        ds.attrs["pressure"] = -1.0
        return "'pressure'"

    def lattice_rho_requested(ds):
        ds.attrs["rho_m_requested"] = "lots"
        return "'rho_m_requested'"

    def run_kp(ds):
        ds.attrs["kp_over_km"] = -25.0
        return "'kp_over_km'"

    def run_loading(ds):
        ds.attrs["loading"] = "shear"
        return "'loading'"

    def run_strain(ds):
        ds["macro_strain_yy"] = ds["macro_strain_yy"] * 2
        return "'macro_strain_yy'"

    def run_modulus(ds):
        ds["effective_modulus"] = ds["effective_modulus"] * 2
        return "'effective_modulus'"

    def run_node_class(ds):
        node = int(np.flatnonzero(ds["node_phase"].values == 2)[0])
        ds["node_class"].values[node] = 1
        return "'node_class'"

    def contact_order(ds):
        ds["contact_q"].values[2] = ds["contact_p"].values[2]
        return "contact_p < contact_q"

    def fracture_status(ds):
        ds.attrs["status"] = "exploded"
        return "'status'"

    def fracture_events(ds):
        ds.attrs["n_events"] += 1
        return "'n_events'"

    def fracture_class(ds):
        ds["event_class"].values[0] = (ds["event_class"].values[0] + 1) % 4
        return "'event_class'"

    def fracture_broken(ds):
        k = int(np.flatnonzero(ds["bond_broken"].values == 0)[0])
        ds["bond_broken"].values[k] = 1
        return "'bond_broken'"

    def fracture_tooth(ds):
        ds["event_tooth"].values[0] = int(ds.attrs["teeth"]) + 1
        return "'event_tooth'"

    def fracture_bond_tooth(ds):
        k = int(np.flatnonzero(ds["bond_tooth"].values == 0)[0])
        ds["bond_tooth"].values[k] = 1
        return "'bond_tooth'"

    def fracture_opening(ds):
        ds.attrs["crack_opening_used"] = 2.0 * float(ds.attrs["crack_opening_used"])
        return "'crack_opening_used'"

    def fracture_threshold(ds):
        ds.attrs["tension_pm"] = 0.0
        return "'tension_pm'"

    def dem_method(ds):
        ds.attrs["method"] = "magic"
        return "'method'"

    def study_loading(ds):
        return ds.assign_coords(loading=["shear", *ds["loading"].values[1:]]), "'loading'"

    def study_kp(ds):
        return ds.assign_coords(kp_over_km=-ds["kp_over_km"].values), "'kp_over_km'"

    def study_no_seed(ds):
        return ds.drop_vars("seed"), "'seed'"

    def study_bins(ds):
        return ds.assign_coords(bin_sigma_yy=ds["bin_sigma_yy"].values[::-1]), "'bin_sigma_yy'"

    def comparison_method(ds):
        return ds.assign_coords(method=["dem", "lattice"]), "'method'"

    def ladder_order(ds):
        return ds.assign_coords(nodes_per_diameter=ds["nodes_per_diameter"].values[::-1]), (
            "'nodes_per_diameter'"
        )

    def ladder_gap(ds):
        return ds.assign_coords(contact_gap=-1.0 - ds["contact_gap"].values), "'contact_gap'"

    def grains_label(ds):
        ds["label"].values[5, 7] = ds.sizes["grain"] + 3
        return "'label'"

    def grains_area(ds):
        ds["grain_area"].values[4] *= 1.5
        return "'grain_area'"

    def grains_count(ds):
        ds.attrs["n_grains"] += 1
        return "'n_grains'"

    def grains_width(ds):
        ds.attrs["width"] *= 2
        return "'width'"

    def grains_param(ds):
        ds.attrs["min_grain_area"] = 0
        return "'min_grain_area'"

    def grains_source_order(ds):  # two grains of a label image out of the input's order
        ds["grain_source_label"] = OTHER_ROUTES["grains", "grain_source_label"](ds)
        ds["grain_source_label"].values[[3, 4]] = ds["grain_source_label"].values[[4, 3]]
        return "variable 'grain_source_label'"

    def comparison_pairs(ds):
        ds.attrs["n_shared_pairs"] = 0
        return "'n_shared_pairs'"

    def run_other_axis(ds):  # a 2D run with a 3D run's axial stress as well
        ds["macro_stress_zz"] = ds["macro_stress_yy"].copy()
        return "variable 'macro_stress_zz'"

    def run_axis_missing(ds):
        return ds.drop_vars("macro_strain_yy"), "variable 'macro_strain_yy'"

    def study_axis_missing(ds):
        return ds.drop_vars("moment_sigma_yy"), "variable 'moment_sigma_yy'"

    return [
        ("packing", "packing", packing_nan), ("packing", "packing", packing_box),
        ("packing", "packing", packing_phi), ("packing", "packing", packing_rattlers),
        ("packing", "packing", packing_param),
        ("lattice", "parameters", lattice_rho_requested),
        ("run", "run", run_kp), ("run", "run", run_loading), ("run", "run", run_strain),
        ("run", "run", run_modulus), ("run", "run", run_node_class),
        ("run", "run", contact_order), ("run", "run", run_other_axis),
        ("run", "run", run_axis_missing), ("study", "study", study_axis_missing),
        ("fracture", "fracture", fracture_status), ("fracture", "fracture", fracture_events),
        ("fracture", "fracture", fracture_class), ("fracture", "fracture", fracture_broken),
        ("fracture", "fracture", fracture_tooth), ("fracture", "fracture", fracture_bond_tooth),
        ("fracture", "fracture", fracture_threshold), ("fracture", "fracture", fracture_opening),
        ("dem", "dem", dem_method), ("dem", "dem", contact_order),
        ("summary", "study", study_loading), ("summary", "study", study_bins),
        ("study", "study", study_loading), ("study", "study", study_kp),
        ("study", "study", study_no_seed),
        ("fracture_study", "fracture study", study_loading),
        ("comparison", "comparison", comparison_method),
        ("comparison", "comparison", comparison_pairs),
        ("convergence", "ladder", ladder_order), ("convergence", "ladder", ladder_gap),
        ("grains", "grains", grains_label), ("grains", "grains", grains_area),
        ("grains", "grains", grains_count), ("grains", "grains", grains_width),
        ("grains", "grains", grains_param), ("grains", "grains", grains_source_order),
    ]  # fmt: skip


CASES = [*_lattice_like("lattice"), *_lattice_like("run"), *_lattice_like("fracture"),
         *_others()]  # fmt: skip


@pytest.mark.parametrize(("kind", "rule", "corrupt"), CASES,
                         ids=[f"{k}-{f.__name__}" for k, _, f in CASES])  # fmt: skip
def test_an_inconsistent_file_is_refused_by_name(tmp_path, capsys, results, kind, rule, corrupt):
    ds = load(results, kind)
    changed = corrupt(ds)
    if isinstance(changed, tuple):
        ds, name = changed
    else:
        name = changed
    refused(tmp_path, capsys, results, kind, ds, name)


def test_every_rule_of_the_contract_has_a_case():
    tested = {(kind, rule) for kind, rule, _ in CASES}
    for kind, spec in contract.KINDS.items():
        for rule in spec.rules:
            assert (kind, rule.name) in tested, f"no case for the rule {rule.name!r} of {kind}"


def test_a_bond_end_out_of_range_is_refused_with_its_index(tmp_path, capsys, results):
    ds = load(results, "lattice")
    ds["bond_j"].values[11] = ds.sizes["node"] + 5
    err = refused(tmp_path, capsys, results, "lattice", ds, "variable 'bond_j'", index=11)
    assert f"node indices in [0, {ds.sizes['node']})" in err


def test_source_files_exist(results):
    for kind, rel in SOURCES.items():
        assert Path(results / rel).is_file(), (kind, rel)
