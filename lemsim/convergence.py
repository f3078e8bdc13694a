"""Resolution convergence: observables against the nodes per diameter (``convergence.nc``).

The convergence study (config section ``convergence``) runs the same samples at a ladder of
lattice resolutions n_d (spacing a = 1 / n_d) and, for each contact-zone variant
``contact_gap``, collects three tables on a shared ``nodes_per_diameter`` dim:

- **stress** (from run summaries): the effective modulus ``E_eff = F_top / (W eps)``, the
  width (standard deviation) of ``sigma_yy / sigma_bar`` over the non-void nodes and its
  tail (the fraction of non-void nodes above 3 ``sigma_bar``), on dims
  ``(contact_gap, nodes_per_diameter, rho_m, kp_over_km, loading, seed)`` (a 3D ladder's
  ``sigma_zz_width`` and ``sigma_zz_tail``);
- **fracture** (from fracture runs): strength and strain at the peak (magnitudes), events,
  broken fraction per bond class and the fraction of grains the cracks debonded, on
  ``(contact_gap, nodes_per_diameter, critical_distance, teeth, rho_m, tension_pm,
  loading, seed)`` with ``fracture_`` names (``teeth``: the bond law, 1 brittle; the
  saw-tooth runs share one crack law, recorded as the attributes ``fracture_crack_opening``,
  ``fracture_crack_strain`` and ``fracture_tooth_spacing``);
- **dem** (from lattice-versus-DEM comparisons): the Kolmogorov-Smirnov distances of f_n,
  f_t and f_t/f_n, the exponential tail rate beta (``tail_beta``) of each method's f_n
  pdf and its fraction of pairs in tension, on ``(contact_gap, nodes_per_diameter,
  comparison_loading)`` with ``dem_`` names.

For every series (every observable at fixed other coordinates, averaged over the seeds) it
adds the relative change at the last refinement, ``(v_N - v_{N-1}) / |v_{N-1}|``, and,
where the last three points are monotone with shrinking steps, the limit of the fit
``v(a) = v_inf + C a^p`` through them (Richardson extrapolation; NaN otherwise).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import xarray as xr

from lemsim import fracture_file as lfracture
from lemsim.contract import CONVERGENCE_VARS
from lemsim.lattice import BOND_PM, geometry_of
from lemsim.params import FractureParams
from lemsim.stress import on_axis
from lemsim.study import axis_of

#: The stress observables: name -> (summary variable, node class, moment) or the scalar;
#: named on the 2D axis, ``yy`` (a 3D ladder's say ``zz``: :func:`stress_observables`).
STRESS = {
    "effective_modulus": ("effective_modulus", None, None),
    "sigma_yy_width": ("moment_sigma_yy", "all", "std"),
    "sigma_yy_tail": ("moment_sigma_yy", "all", "fraction_above_3"),
}


def stress_observables(axis: str) -> dict[str, tuple[str, str | None, str | None]]:
    """:data:`STRESS` named on the loading axis ``axis`` (``"yy"`` 2D, ``"zz"`` 3D)."""
    return {on_axis(name, axis): (on_axis(var, axis), cls, moment)
            for name, (var, cls, moment) in STRESS.items()}  # fmt: skip


FRACTURE = ("peak_stress", "peak_strain", "n_events", "broken_fraction", "debonded_grains")
DEM = ("ks_f_n", "ks_f_t", "ks_f_t_over_f_n", "tail_beta", "tension_fraction")
#: The observables of ``convergence.nc`` per part of the study, as named there.
OBSERVABLES = {
    "stress": tuple(STRESS),
    "fracture": tuple(f"fracture_{v}" for v in FRACTURE),
    "dem": tuple(f"dem_{v}" for v in DEM),
}
LADDER = "nodes_per_diameter"
#: The smallest convergence order whose extrapolation is reported: on three points a slower
#: apparent order cannot be told from a divergence, and its limit lies far off.
MIN_ORDER = 0.5
#: The saw-tooth law's crack parameters (lemsim.params.FractureParams): the fracture runs
#: with teeth > 1 share them, and convergence.nc records them as ``fracture_`` attributes.
SAWTOOTH_LAW = ("crack_opening", "crack_strain", "tooth_spacing")

#: The value of each SAWTOOTH_LAW key in a run that does not record it (older files): the
#: FractureParams default.
_LAW_DEFAULTS = {f.name: f.default for f in dataclasses.fields(FractureParams)
                 if f.name in SAWTOOTH_LAW}  # fmt: skip


def _resolution_dims(ds: xr.Dataset, attrs: dict, path: str) -> xr.Dataset:
    for key in (LADDER, "contact_gap"):
        if key not in attrs:
            raise ValueError(f"{path}: lacks the attribute {key!r} (made by an older lemsim?)")
    return ds.expand_dims(
        {"contact_gap": [float(attrs["contact_gap"])], LADDER: [int(attrs[LADDER])]}
    )


def stress_entry(summary: xr.Dataset, path: str = "summary") -> xr.Dataset:
    """The stress observables of one run summary, with ``contact_gap`` and ladder dims."""
    out = {}
    for name, (var, cls, moment) in stress_observables(axis_of(summary)).items():
        v = summary[var]
        if cls is not None:
            v = v.sel(node_class=cls, moment=moment, drop=True)
        out[name] = v
    return _resolution_dims(xr.Dataset(out), summary.attrs, path)


def debonded_grains(run: xr.Dataset) -> float:
    """Fraction of the grains of a fracture run with at least one broken interface bond.

    A crack pattern's resolution-independent trace: grains are the packing's disks
    (``particle_source``: the periodic images of one disk are one grain), counted where
    they have lattice nodes.
    """
    _, bi, bj, cls = geometry_of(run)
    part = run["node_particle"].values
    source = run["particle_source"].values
    broken = (run["bond_broken"].values == 1) & (cls == BOND_PM)
    ends = np.concatenate([part[bi[broken]], part[bj[broken]]])
    hit = np.unique(source[ends[ends >= 0]])
    present = np.unique(source[part[part >= 0]])
    return float(hit.size / present.size) if present.size else float("nan")


def fracture_entry(run: xr.Dataset, path: str = "fracture run") -> xr.Dataset:
    """The fracture observables of one fracture run, ``fracture_`` names."""
    s = lfracture.summarize(run, int(run.attrs["packing_seed"]), str(run.attrs["rho_m_requested"]))
    s["debonded_grains"] = xr.full_like(s["peak_stress"], debonded_grains(run))
    # Magnitudes: a relative change then reads the same way in both loadings.
    s["peak_stress"], s["peak_strain"] = abs(s["peak_stress"]), abs(s["peak_strain"])
    s = s[list(FRACTURE)].rename({v: f"fracture_{v}" for v in FRACTURE})
    if "critical_distance" not in run.attrs:
        raise ValueError(f"{path}: lacks the attribute 'critical_distance' (made by an older "
                         "lemsim?)")  # fmt: skip
    s = s.expand_dims(critical_distance=[float(run.attrs["critical_distance"])],
                      teeth=[int(run.attrs.get("teeth", 1))])  # fmt: skip
    s.attrs = {k: v for k, v in s.attrs.items() if k in SAWTOOTH_LAW}
    return _resolution_dims(s, run.attrs, path)


def _sawtooth_law(entries: list[xr.Dataset]) -> dict[str, float | str]:
    """The crack law the saw-tooth entries share, as ``fracture_`` attributes.

    Raises ``ValueError`` if they differ: a ladder of one law at a fixed crack opening
    and another at a fixed crack strain would not measure a convergence.
    """

    def law(attrs: dict) -> tuple[float | str, ...]:
        return tuple(type(_LAW_DEFAULTS[k])(attrs.get(k, _LAW_DEFAULTS[k])) for k in SAWTOOTH_LAW)

    laws = {law(e.attrs) for e in entries if any(k in e.attrs for k in SAWTOOTH_LAW)}
    if len(laws) > 1:
        given = "; ".join(", ".join(f"{k} {v!r}" for k, v in zip(SAWTOOTH_LAW, law, strict=True))
                          for law in sorted(laws))  # fmt: skip
        raise ValueError(f"convergence: the saw-tooth fracture runs differ in their crack law "
                         f"({given}): expected one across the ladder")  # fmt: skip
    return (
        {f"fracture_{k}": v for k, v in zip(SAWTOOTH_LAW, laws.pop(), strict=True)} if laws else {}
    )


def dem_entry(comparison: xr.Dataset, path: str = "comparison") -> xr.Dataset:
    """The force-comparison observables of one comparison, ``dem_`` names."""
    ds = comparison[list(DEM)].rename({v: f"dem_{v}" for v in DEM})
    ds = ds.expand_dims(comparison_loading=[str(comparison.attrs["loading"])])
    return _resolution_dims(ds, comparison.attrs, path)


def last_change(values: np.ndarray) -> float:
    """Relative change at the last refinement, ``(v[-1] - v[-2]) / |v[-2]|`` (NaN if short)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2 or v[-2] == 0.0:
        return float("nan")
    return float((v[-1] - v[-2]) / abs(v[-2]))


def extrapolate(nodes_per_diameter: np.ndarray, values: np.ndarray) -> tuple[float, float]:
    """Limit ``v_inf`` and order ``p`` of ``v = v_inf + C a^p`` through the last three points.

    ``a = 1 / nodes_per_diameter``. Only where the three are monotone with a shrinking step
    (``|v3 - v2| < |v2 - v1|`` on a ladder refined by a constant or growing ratio) and an
    order ``p >= MIN_ORDER``; otherwise ``(nan, nan)``. ``p`` solves
    ``(v1 - v2) / (v2 - v3) = (a1^p - a2^p) / (a2^p - a3^p)`` by bisection on (0, 20].
    """
    nd = np.asarray(nodes_per_diameter, dtype=float)
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    nd, v = nd[ok], v[ok]
    if v.size < 3:
        return float("nan"), float("nan")
    a = 1.0 / nd[-3:]
    v1, v2, v3 = v[-3:]
    d12, d23 = v1 - v2, v2 - v3
    if d12 == 0.0 or d23 == 0.0 or np.sign(d12) != np.sign(d23) or abs(d23) >= abs(d12):
        return float("nan"), float("nan")
    target = d12 / d23

    def ratio(p: float) -> float:
        return (a[0] ** p - a[1] ** p) / (a[1] ** p - a[2] ** p)

    lo, hi = 1e-6, 20.0
    if not ratio(lo) <= target <= ratio(hi):
        return float("nan"), float("nan")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ratio(mid) < target else (lo, mid)
    p = 0.5 * (lo + hi)
    if p < MIN_ORDER:
        return float("nan"), float("nan")
    c = d23 / (a[1] ** p - a[2] ** p)
    return float(v3 - c * a[2] ** p), float(p)


def _series_stats(mean: xr.DataArray) -> tuple[xr.DataArray, xr.DataArray, xr.DataArray]:
    nd = mean[LADDER].values
    change = xr.apply_ufunc(last_change, mean, input_core_dims=[[LADDER]], vectorize=True)
    limit, order = xr.apply_ufunc(
        lambda v: extrapolate(nd, v), mean, input_core_dims=[[LADDER]], output_core_dims=[[], []],
        vectorize=True,
    )  # fmt: skip
    return change, limit, order


def assemble(
    stress: list[xr.Dataset], fracture: list[xr.Dataset], dem: list[xr.Dataset]
) -> xr.Dataset:
    """``convergence.nc`` from the entries of the three ``*_entry`` functions.

    The entries are combined by coordinates; each observable gets its seed mean and
    standard deviation, last relative change and extrapolated limit (module docstring).
    """
    law = _sawtooth_law(fracture)
    parts = []
    for entries in (stress, fracture, dem):
        if entries:
            # Outer: a ladder may run one loading at more resolutions than another.
            parts.append(xr.combine_by_coords(entries, combine_attrs="drop", join="outer"))
    if not parts:
        raise ValueError("convergence: no run summaries, fracture runs or comparisons given")
    ds = xr.merge(parts, combine_attrs="drop", join="outer")
    for name, var in CONVERGENCE_VARS.items():
        if name in ds:
            ds[name].attrs = var.attrs()
    ds = ds.sortby(LADDER)
    if ds.sizes[LADDER] < 2:
        raise ValueError(
            f"convergence: expected at least 2 resolutions, got nodes_per_diameter "
            f"{ds[LADDER].values.tolist()}"
        )
    for name in list(ds.data_vars):
        v = ds[name]
        mean = v.mean("seed") if "seed" in v.dims else v
        change, limit, order = _series_stats(mean)
        units = v.attrs.get("units", "1")
        ds[f"{name}_seed_mean"] = mean.assign_attrs(units=units, long_name=f"{name}, seed mean")
        if "seed" in v.dims:
            std = v.std("seed", ddof=1 if v.sizes["seed"] > 1 else 0)
            ds[f"{name}_seed_std"] = std.assign_attrs(
                units=units, long_name=f"{name}, standard deviation over the seeds")  # fmt: skip
        ds[f"{name}_last_change"] = change.assign_attrs(
            units="1", long_name=f"relative change of the seed mean of {name} at the last "
            "refinement")  # fmt: skip
        ds[f"{name}_limit"] = limit.assign_attrs(
            units=units, long_name=f"extrapolated a -> 0 limit of the seed mean of {name} "
            "(NaN: not monotone with shrinking steps)")  # fmt: skip
        ds[f"{name}_order"] = order.assign_attrs(
            units="1", long_name=f"convergence order p of {name} (v_inf + C a^p)"
        )
    ds[LADDER].attrs.update(units="1", long_name="lattice nodes per mean diameter")
    ds["contact_gap"].attrs.update(
        units="d_mean", long_name="contact-zone gap (lattice.contact_gap)"
    )
    if "critical_distance" in ds.coords:
        ds["critical_distance"].attrs.update(
            units="d_mean", long_name="critical distance of the fracture criterion"
        )
    if "teeth" in ds.coords:
        ds["teeth"].attrs.update(units="1", long_name="teeth of the bond law (1: brittle)")
    ds.attrs.update(law)
    return ds
