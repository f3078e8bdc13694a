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
(:func:`lemsim.lattice.bond_classes`); :func:`lemsim.lattice.geometry_of` rebuilds them
from :func:`lemsim.lattice.lattice_base`, the part of the lattice file a run file starts
from, and the data contract checks that the bond count agrees. The lattice file itself is
named, with its SHA-256, in the attributes ``input_file`` and ``input_sha256``. Fracture
files (:mod:`lemsim.fracture_file`) start from the same base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from lemsim import forces as lforces
from lemsim import stress as lstress
from lemsim.contract import RUN_VARS, layout
from lemsim.lattice import BOND_PP, VOID, Lattice, cell_volume, cross_section, lattice_base
from lemsim.params import SolveParams
from lemsim.solver import Solution, bond_geometry, solve


@dataclass(frozen=True)
class Run:
    """A solved lattice with its derived fields.

    Attributes
    ----------
    solution
        The equilibrium (:class:`lemsim.solver.Solution`).
    stress
        Moreau node stresses ``(n_nodes, C)`` (:func:`lemsim.stress.components`: xx, yy,
        xy in 2D; xx, yy, zz, yz, xz, xy in 3D), tension positive, in k_m per mean diameter.
    node_class
        0 void, 1 particle interior, 2 particle contact zone, 3 matrix.
    contacts
        Forces between particle pairs (:class:`lemsim.forces.ContactForces`).
    grains
        Grain and matrix stresses (:class:`lemsim.stress.GrainStress`).
    macro_stress
        ``F_top / W`` (3D: ``F_top`` over the cells' cross-section,
        :func:`lemsim.lattice.cross_section`): the axial stress, tension positive (the file's
        ``macro_stress_yy``, ``macro_stress_zz`` in 3D).
    effective_modulus
        ``macro_stress / strain``.
    virial_mismatch
        ``|sum_i V sigma^i_axial - F_top L| / |F_top L|``: an exact identity, so round-off.
    """

    solution: Solution
    stress: np.ndarray
    node_class: np.ndarray
    contacts: lforces.ContactForces
    grains: lstress.GrainStress
    macro_stress: float
    effective_modulus: float
    virial_mismatch: float


def run(lattice: Lattice, params: SolveParams, name: str = "lattice") -> Run:
    """Solve ``lattice`` under ``params`` and derive node stresses and pair forces."""
    sol = solve(lattice, params, name=name)
    dim = lattice.dimension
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
        None if lattice.grain_shape == "disk" else lattice.positions,
    )  # fmt: skip
    grains = lstress.grain_stress(lattice.node_phase, lattice.node_particle, sigma,
                                  lattice.particles.radius.size, lattice.spacing)  # fmt: skip
    macro = sol.f_top / cross_section(lattice.shape, lattice.spacing, lattice.size)
    total = float(np.sum(sigma[:, dim - 1])) * cell_volume(dim, lattice.spacing)
    expected = sol.f_top * sol.platen_distance
    mismatch = abs(total - expected) / abs(expected) if expected != 0 else 0.0
    return Run(
        solution=sol,
        stress=sigma,
        node_class=cls,
        contacts=contacts,
        grains=grains,
        macro_stress=macro,
        effective_modulus=macro / sol.strain,
        virial_mismatch=mismatch,
    )


def to_dataset(lattice_ds: xr.Dataset, result: Run, params: SolveParams) -> xr.Dataset:
    """The ``run`` file: the lattice dataset's variables plus the solution (see module)."""
    sol = result.solution
    c = result.contacts
    dim = sol.u.shape[1]
    names = lstress.component_names(dim)
    axis = lstress.axial(dim)
    ds = lattice_base(lattice_ds)
    ds = ds.assign(
        layout(
            RUN_VARS,
            {
                **{f"u_{a}": sol.u[:, k] for k, a in enumerate("xyz"[:dim])},
                **{f"sigma_{a}": result.stress[:, k] for k, a in enumerate(names)},
                "node_class": result.node_class,
                "node_loaded": sol.loaded,
                "bond_force": sol.bond_force,
                "bond_active": sol.bond_active,
                "contact_p": c.p,
                "contact_q": c.q,
                "f_n": c.f_n,
                "f_t": c.f_t,
                **{f"branch_{a}": c.branch[:, k] for k, a in enumerate("xyz"[:dim])},
                **{f"normal_{a}": c.normal[:, k] for k, a in enumerate("xyz"[:dim])},
                **grain_vars(result.grains),
                "force_mismatch": c.mismatch,
                f"macro_stress_{axis}": result.macro_stress,
                f"macro_strain_{axis}": sol.strain,
                "effective_modulus": result.effective_modulus,
                "solver_residual": sol.residual,
                "active_set_iterations": sol.newton_iterations,
            },
            dimension=dim,
        )
    )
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
            **({"cg_runs": " ".join(f"{its}:{res:.3e}" for its, res in sol.cg_runs)}
               if sol.cg_runs else {}),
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


def grain_vars(g: lstress.GrainStress) -> dict[str, np.ndarray | float]:
    """The run file's grain-stress values (``particle`` dim) and matrix scalars, by name."""
    names = lstress.component_names(g.principal.shape[1])
    return {
        "grain_area": g.area,
        **{f"grain_sigma_{c}": g.sigma[:, k] for k, c in enumerate(names)},
        **{f"grain_sigma_{k + 1}": g.principal[:, k] for k in range(g.principal.shape[1])},
        "grain_load_share": g.load_share,
        "matrix_area": g.matrix_area,
        **{f"matrix_sigma_{c}": g.matrix_sigma[k] for k, c in enumerate(names)},
        "matrix_load_share": g.matrix_load_share,
    }
