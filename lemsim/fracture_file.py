"""The fracture file of one run, and the fracture study of many.

They are the data contract's ``fracture`` and ``fracture_study`` kinds (:mod:`lemsim.contract`).

:func:`to_dataset` lays a :class:`lemsim.fracture.FractureResult` out as a file: the
lattice's phases and particles (no geometry: :func:`lemsim.lattice.geometry_of` rebuilds
it), the event log, the final state per bond and the summary. :func:`summarize` takes one
file's scalars onto the grid's dims and :func:`aggregate` combines them.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from lemsim.contract import FRACTURE_STUDY_VARS, FRACTURE_VARS, layout, plain
from lemsim.fracture import FractureResult
from lemsim.lattice import BOND_NAMES, lattice_base
from lemsim.params import FractureParams, SolveParams


def to_dataset(
    lattice_ds: xr.Dataset, result: FractureResult, params: SolveParams, fparams: FractureParams
) -> xr.Dataset:
    """The ``fracture`` file: the lattice's phases and particles, the event log, the summary.

    Like a run file it holds no geometry (:func:`lemsim.lattice.lattice_base`): node positions,
    bond ends and bond classes, in the order of the ``bond`` dimension, are rebuilt by
    :func:`lemsim.lattice.geometry_of`. Dims ``event`` (one per break or tooth, in order) and
    ``bond_class`` (p, m, pm, pp) join the lattice's ``node``, ``bond`` and ``particle``.
    """
    ds = lattice_base(lattice_ds)
    cls = lattice_ds["bond_class"].values
    total = np.bincount(cls, minlength=len(BOND_NAMES))
    broken = np.bincount(cls[result.broken], minlength=len(BOND_NAMES))
    fraction = np.divide(broken, total, out=np.zeros(len(BOND_NAMES)), where=total > 0)
    i, j = lattice_ds["bond_i"].values[result.bond], lattice_ds["bond_j"].values[result.bond]
    axes = "xyz" if "node_z" in lattice_ds else "xy"
    middle = {f"event_{a}": 0.5 * (lattice_ds[f"node_{a}"].values[i]
                                   + lattice_ds[f"node_{a}"].values[j]) for a in axes}  # fmt: skip
    ds = ds.assign_coords(bond_class_name=("bond_class", list(BOND_NAMES)))
    # The iterative path's work: CG iterations per event, in all, and the worst residual.
    cg_events, cg_attrs = {}, {}
    if result.backend == "amg":
        cg_events = {"event_cg_iterations": result.cg_iterations}
        cg_attrs = {"cg_iterations": int(result.cg_iterations.sum()),
                    "max_cg_residual": result.cg_residual}  # fmt: skip
    ds = ds.assign(
        layout(
            FRACTURE_VARS,
            {
                "event_load_factor": result.load_factor,
                "event_strain": result.strain,
                "event_stress": result.stress,
                "event_stress_after": result.stress_after,
                "event_bond": result.bond,
                "event_tooth": result.tooth,
                "event_class": result.bond_class,
                "event_mode": result.compressive,
                "event_force": result.force,
                **middle,
                "event_contacts_changed": result.contacts_changed,
                "event_residual": result.residual,
                **cg_events,
                "bond_broken": result.broken,
                "bond_break_event": result.break_event,
                "bond_tooth": result.bond_tooth,
                "broken_fraction": fraction,
                "broken_count": broken,
                "peak_stress": result.peak_stress,
                "peak_strain": result.peak_strain,
                "effective_modulus": result.effective_modulus,
            },
        )
    )
    ds.attrs.update(
        {
            **params.as_attrs(),
            **fparams.as_attrs(),
            "crack_opening_used": fparams.crack_opening_at(float(lattice_ds.attrs["spacing"])),
            "status": result.status,
            "n_events": int(result.bond.size),
            "peak_event": result.peak_event,
            "factorizations": result.factorizations,
            "triangular_solves": result.triangular_solves,
            "solver_backend": result.backend,
            **cg_attrs,
            "max_event_residual": float(result.residual.max()) if result.residual.size else 0.0,
        }
    )
    return ds


#: Attributes a fracture study's runs share (the model and the criterion, not a grid dim):
#: the study records them, and refuses runs that differ in one.
STUDY_MODEL_ATTRS = ("dimension", "nodes_per_diameter", "contact_gap", "kp_over_km", "contact_law",
                     "critical_distance", "average_over", "softening", "stop_fraction",
                     "teeth", "crack_opening", "crack_strain", "tooth_spacing")  # fmt: skip


def summarize(ds: xr.Dataset, seed: int, rho_m: str) -> xr.Dataset:
    """One fracture run's scalars with length-1 grid dims, for :func:`aggregate`.

    Grid dims: ``rho_m`` (as requested, a string like the stress study's), ``tension_pm``
    (the interface strength), ``loading`` and ``seed``. The attributes are the run's
    :data:`STUDY_MODEL_ATTRS` that it records.
    """
    keep = ["broken_fraction", "broken_count", "peak_stress", "peak_strain",
            "effective_modulus"]  # fmt: skip
    out = ds[keep].reset_coords(drop=False)
    # The study's own variables (FRACTURE_STUDY_VARS): scalars here, on the grid below.
    own = {
        "n_events": ds.attrs["n_events"],
        "rho_m_obtained": float(ds.attrs["rho_m"]),
        "strength_over_modulus": float(ds["peak_stress"]) / float(ds["effective_modulus"]),
    }
    for name, value in own.items():
        _, data, attrs = FRACTURE_STUDY_VARS[name].variable(value)
        out[name] = ((), data, attrs)
    grid = {"rho_m": [rho_m], "tension_pm": [float(ds.attrs["tension_pm"])],
            "loading": [str(ds.attrs["loading"])], "seed": [int(seed)]}  # fmt: skip
    out = out.expand_dims(grid)
    out.attrs = {k: plain(ds.attrs[k]) for k in STUDY_MODEL_ATTRS if k in ds.attrs}
    if out.attrs.get("teeth", 1) == 1:  # no softening line: the crack opening is unused
        out.attrs.pop("crack_opening", None)
        out.attrs.pop("crack_strain", None)
        out.attrs.pop("tooth_spacing", None)
    if out.attrs.get("critical_distance", 0.0) == 0.0:  # no average: nothing to average over
        out.attrs.pop("average_over", None)
    return out


def aggregate(summaries: list[xr.Dataset]) -> xr.Dataset:
    """The fracture study: the summaries combined over their grid dims.

    Its attributes are the model attributes the summaries share.

    Raises
    ------
    ValueError
        If two summaries differ in one of :data:`STUDY_MODEL_ATTRS` (runs of different
        models or criteria would be mixed in one cell of the grid's dims).
    """
    attrs = dict(summaries[0].attrs) if summaries else {}
    for i, s in enumerate(summaries[1:], start=2):
        differ = [k for k in sorted(set(attrs) | set(s.attrs)) if attrs.get(k) != s.attrs.get(k)]
        if differ:
            what = ", ".join(f"{k!r} ({attrs.get(k)!r} against {s.attrs.get(k)!r})" for k in differ)
            raise ValueError(f"fracture runs 1 and {i} differ in {what}; a fracture study "
                             "holds the runs of one model")  # fmt: skip
    ds = xr.combine_by_coords(summaries, combine_attrs="drop")
    if "bond_class_name" in ds.data_vars:  # the labels of the bond_class dim
        ds = ds.set_coords("bond_class_name")
    for name in ds.data_vars:  # combining drops them: each variable's declared ones
        ds[name].attrs = FRACTURE_STUDY_VARS[name].attrs()
    ds.attrs.update(attrs)
    ds["rho_m"].attrs.update(long_name="matrix fraction as requested", units="1")
    ds["tension_pm"].attrs.update(long_name="interface tensile threshold", units="k_m a")
    return ds
