"""One solve of a lattice, end to end: equilibrium, node stresses, pair forces, the run file.

:func:`run` chains :func:`lemsim.solver.solve`, :func:`lemsim.stress.node_stress` and
:func:`lemsim.forces.contact_forces`; :func:`to_dataset` lays the result out as the ``run``
file of the data contract (:mod:`lemsim.contract`): the lattice's attributes, node phases
and particles (:data:`RUN_LATTICE_VARS`), the fields of the solution, one ``contact`` per
particle pair joined by contact bonds or a bridge, and the macroscopic and solver figures.

A run file does not repeat the lattice's geometry: node positions follow from ``nx``,
``ny`` and ``spacing`` (:func:`lemsim.lattice.node_positions`), and the bonds, in the
order of the ``bond`` dimension, are the lattice's nearest-neighbour pairs with no void end
(:func:`lemsim.lattice.solid_bonds`), their classes given by the end nodes
(:func:`lemsim.lattice.bond_classes`); :func:`geometry` rebuilds them, and the data contract
checks that the bond count agrees. The lattice file itself is named, with its SHA-256, in
the attributes ``input_file`` and ``input_sha256``. Fracture files
(:mod:`lemsim.fracture`) start from the same :func:`lattice_base`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from lemsim import forces as lforces
from lemsim import stress as lstress
from lemsim.lattice import (
    BOND_PP,
    RUN_LATTICE_VARS,
    VOID,
    Lattice,
    bond_classes,
    node_positions,
    solid_bonds,
)
from lemsim.params import SolveParams
from lemsim.solver import Solution, bond_geometry, solve

#: Global attributes of an input file that describe that file, not the run.
_PROVENANCE = ("Conventions", "title", "source", "history", "lemsim_kind")

STRESS_UNITS = "k_m d_mean-1"
FORCE_UNITS = "k_m d_mean"


@dataclass(frozen=True)
class Run:
    """A solved lattice with its derived fields.

    Attributes
    ----------
    solution
        The equilibrium (:class:`lemsim.solver.Solution`).
    stress
        Moreau node stresses ``(n_nodes, 3)``: xx, yy, xy, tension positive, in k_m per
        mean diameter.
    node_class
        0 void, 1 particle interior, 2 particle contact zone, 3 matrix.
    contacts
        Forces between particle pairs (:class:`lemsim.forces.ContactForces`).
    grains
        Grain and matrix stresses (:class:`lemsim.stress.GrainStress`).
    macro_stress_yy
        ``F_top / W``, tension positive.
    effective_modulus
        ``macro_stress_yy / strain``.
    virial_mismatch
        ``|sum_i V sigma^i_yy - F_top L| / |F_top L|``: an exact identity, so round-off.
    """

    solution: Solution
    stress: np.ndarray
    node_class: np.ndarray
    contacts: lforces.ContactForces
    grains: lstress.GrainStress
    macro_stress_yy: float
    effective_modulus: float
    virial_mismatch: float


def run(lattice: Lattice, params: SolveParams, name: str = "lattice") -> Run:
    """Solve ``lattice`` under ``params`` and derive node stresses and pair forces."""
    sol = solve(lattice, params, name=name)
    length, e = bond_geometry(lattice)
    sigma = lstress.node_stress(
        lattice.node_x.size, lattice.bond_i, lattice.bond_j, length, e, sol.bond_force,
        lattice.spacing,
    )  # fmt: skip
    cls = lstress.node_classes(lattice.node_phase, lattice.bond_i, lattice.bond_j,
                               lattice.bond_class)  # fmt: skip
    contacts = lforces.contact_forces(
        lattice.node_phase, lattice.node_particle, lattice.node_bridge, lattice.bond_i,
        lattice.bond_j, lattice.bond_class, e, sol.bond_force, lattice.particles.x,
        None if lattice.grain_shape == "disk" else np.column_stack([lattice.node_x,
                                                                   lattice.node_y]),
    )  # fmt: skip
    grains = lstress.grain_stress(lattice.node_phase, lattice.node_particle, sigma,
                                  lattice.particles.radius.size, lattice.spacing)  # fmt: skip
    macro = sol.f_top / lattice.width
    total = float(np.sum(sigma[:, 1])) * lstress.cell_area(lattice.spacing)
    expected = sol.f_top * sol.platen_distance
    mismatch = abs(total - expected) / abs(expected) if expected != 0 else 0.0
    return Run(
        solution=sol,
        stress=sigma,
        node_class=cls,
        contacts=contacts,
        grains=grains,
        macro_stress_yy=macro,
        effective_modulus=macro / sol.strain,
        virial_mismatch=mismatch,
    )


def lattice_base(lattice_ds: xr.Dataset) -> xr.Dataset:
    """The lattice's variables and parameters that a run or fracture file starts from.

    Only :data:`RUN_LATTICE_VARS` (node phases and particles), no geometry: :func:`geometry`
    rebuilds it (module docstring). The lattice file's own provenance is dropped and its
    input (the packing) kept as ``packing_file`` and ``packing_sha256``.
    """
    ds = lattice_ds[[name for name in RUN_LATTICE_VARS if name in lattice_ds]]
    ds.attrs = {k: v for k, v in lattice_ds.attrs.items() if k not in _PROVENANCE}
    for key in ("input_file", "input_sha256"):
        if key in ds.attrs:
            ds.attrs["packing_" + key.removeprefix("input_")] = ds.attrs.pop(key)
    return ds


def to_dataset(lattice_ds: xr.Dataset, result: Run, params: SolveParams) -> xr.Dataset:
    """The ``run`` file: the lattice dataset's variables plus the solution (see module)."""
    sol = result.solution
    node, bond, contact = "node", "bond", "contact"
    c = result.contacts
    flags = lstress.NODE_CLASSES
    ds = lattice_base(lattice_ds)
    disp = {"units": "d_mean"}
    stress = {"units": STRESS_UNITS}
    force = {"units": FORCE_UNITS}
    ds = ds.assign(
        {
            "u_x": (node, sol.u[:, 0], {**disp, "long_name": "node displacement x"}),
            "u_y": (node, sol.u[:, 1], {**disp, "long_name": "node displacement y"}),
            "sigma_xx": (node, result.stress[:, 0],
                         {**stress, "long_name": "Moreau node stress xx, tension positive"}),
            "sigma_yy": (node, result.stress[:, 1],
                         {**stress, "long_name": "Moreau node stress yy, tension positive"}),
            "sigma_xy": (node, result.stress[:, 2],
                         {**stress, "long_name": "Moreau node stress xy"}),
            "node_class": (node, result.node_class, {
                "flag_values": np.arange(len(flags), dtype=np.int8),
                "flag_meanings": " ".join(flags), "units": "1",
                "long_name": "node class for the stress distributions"}),
            "node_loaded": (node, sol.loaded.astype(np.int8), {
                "units": "1", "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "unloaded loaded",
                "long_name": "node connected to both platens through active bonds"}),
            "bond_force": (bond, sol.bond_force,
                           {**force, "long_name": "axial bond force N, tension positive"}),
            "bond_active": (bond, sol.bond_active.astype(np.int8), {
                "units": "1", "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "inactive active",
                "long_name": "bond carries load (not an open contact, in the loaded part)"}),
            "contact_p": (contact, c.p.astype(np.int32),
                          {"units": "1", "long_name": "first particle of the pair (p < q)"}),
            "contact_q": (contact, c.q.astype(np.int32),
                          {"units": "1", "long_name": "second particle of the pair"}),
            "f_n": (contact, c.f_n, {**force, "long_name": "normal force of q on p, "
                                     "compression positive"}),
            "f_t": (contact, c.f_t, {**force, "long_name": "tangential force of q on p "
                                     "along the normal turned by +90 degrees"}),
            "branch_x": (contact, c.branch[:, 0], {**disp, "long_name": "branch vector "
                                                   "c_q - c_p, x"}),
            "branch_y": (contact, c.branch[:, 1], {**disp, "long_name": "branch vector "
                                                   "c_q - c_p, y"}),
            "normal_x": (contact, c.normal[:, 0], {"units": "1", "long_name": "unit normal "
                         "from p to q, x (line of centres of disks; contact geometry of "
                         "grains of any shape)"}),
            "normal_y": (contact, c.normal[:, 1], {"units": "1", "long_name": "unit normal "
                         "from p to q, y"}),
            **grain_vars(result.grains),
            "force_mismatch": (contact, c.mismatch, {**force, "long_name": "action-reaction "
                               "difference |F(q on p) + F(p on q)| of the two readings"}),
            "macro_stress_yy": ((), result.macro_stress_yy,
                                {**stress, "long_name": "macroscopic stress F_top / W"}),
            "macro_strain_yy": ((), sol.strain,
                                {"units": "1", "long_name": "imposed strain, tension positive"}),
            "effective_modulus": ((), result.effective_modulus,
                                  {**stress, "long_name": "F_top / (W strain)"}),
            "solver_residual": ((), sol.residual, {"units": "1", "long_name":
                                "out-of-balance force over the norm of the platen reactions"}),
            "active_set_iterations": ((), np.int32(sol.newton_iterations), {
                "units": "1", "long_name": "semismooth Newton (active-set) iterations"}),
        }
    )  # fmt: skip
    mean_fn = float(np.mean(np.abs(c.f_n))) if c.f_n.size else 0.0
    ds.attrs.update(
        {
            **params.as_attrs(),
            "f_top": sol.f_top,
            "platen_distance": sol.platen_distance,
            "solver_backend": sol.backend,
            "factorizations": sol.factorizations,
            "linear_solves": sol.linear_solves,
            "cg_iterations": sol.cg_iterations,
            "contacts_changed": " ".join(str(n) for n in sol.contacts_changed),
            "eps": sol.eps,
            "n_loaded_nodes": int(sol.loaded.sum()),
            "n_unloaded_solid_nodes": int(np.sum(~sol.loaded & (lattice_ds["node_phase"].values
                                                               != VOID))),
            "n_open_contact_bonds": int(np.sum((lattice_ds["bond_class"].values == BOND_PP)
                                               & ~sol.bond_active & sol.loaded[
                                                   lattice_ds["bond_i"].values])),
            "virial_mismatch": result.virial_mismatch,
            "force_mismatch_mean_over_mean_f_n": (float(c.mismatch.mean()) / mean_fn
                                                 if mean_fn > 0 else 0.0),
        }
    )  # fmt: skip
    return ds


def grain_vars(g: lstress.GrainStress) -> dict:
    """The run file's grain-stress variables (``particle`` dim) and matrix scalars."""
    part = "particle"
    stress = {"units": STRESS_UNITS}
    out = {
        "grain_area": (part, g.area, {"units": "d_mean2", "long_name": "grain area n_p V "
                       "(0: no node in the sample)"}),
        **{f"grain_sigma_{c}": (part, g.sigma[:, k], {**stress, "long_name": f"grain-averaged "
           f"stress {c}, tension positive"}) for k, c in enumerate(("xx", "yy", "xy"))},
        "grain_sigma_1": (part, g.principal[:, 0], {**stress, "long_name": "larger principal "
                          "grain stress"}),
        "grain_sigma_2": (part, g.principal[:, 1], {**stress, "long_name": "smaller principal "
                          "grain stress"}),
        "grain_load_share": (part, g.load_share, {"units": "1", "long_name": "A_p sigma^p_yy "
                             "over the sample's sum_i V sigma^i_yy"}),
        "matrix_area": ((), g.matrix_area, {"units": "d_mean2", "long_name": "matrix area"}),
        **{f"matrix_sigma_{c}": ((), g.matrix_sigma[k], {**stress, "long_name": "matrix-"
           f"averaged stress {c}"}) for k, c in enumerate(("xx", "yy", "xy"))},
        "matrix_load_share": ((), g.matrix_load_share, {"units": "1", "long_name": "A_m "
                              "sigma^m_yy over the sample's sum_i V sigma^i_yy"}),
    }  # fmt: skip
    return out


def geometry(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Node positions ``(n, 2)``, bond ends ``i``, ``j`` and bond classes of a run or fracture file.

    Rebuilt from the attributes ``nx``, ``ny``, ``spacing`` and the node phases and
    particles, exactly as :func:`lemsim.lattice.build_lattice` made them (module docstring).
    """
    nx, ny, spacing = int(ds.attrs["nx"]), int(ds.attrs["ny"]), float(ds.attrs["spacing"])
    phase, particle = ds["node_phase"].values, ds["node_particle"].values
    bi, bj = solid_bonds(nx, ny, phase)
    return node_positions(nx, ny, spacing), bi, bj, bond_classes(phase, particle, bi, bj)
