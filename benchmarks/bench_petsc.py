"""One 3D bilateral CG solve by pyamg (lemsim's iterative path) and by PETSc's GAMG over MPI.

Two steps, two Pythons (PETSc with MPI comes from Debian's python3-petsc4py and
python3-mpi4py, for the system Python; pip has no such build):

    python benchmarks/bench_petsc.py save --spheres 300 --nd 8 --out system.npz
    PETSC_DIR=/usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-real \\
        mpiexec -n 2 /usr/bin/python3 benchmarks/bench_petsc.py gamg system.npz

``save`` builds the sample (300 spheres, rho_m 0.05, contact zones 0.05, k_p 25, bilateral
compression), keeps the free dofs of whole nodes (3 x 3 blocks stay whole), writes the
matrix, the right-hand side and the node positions, and times pyamg's set-up and CG to
1e-8. ``gamg`` loads them on every rank, distributes the rows (MPIAIJ, block size 3), sets
the rigid-body modes as near-null space and times GAMG's set-up and CG to 1e-8.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def save(spheres: int, nd: int, out: str) -> None:
    """Write the system of the sample and time pyamg on it."""
    import pyamg

    from lemsim.lattice import build_lattice
    from lemsim.linear import full_matrix, pcg, upper_matrix
    from lemsim.packing import make_packing
    from lemsim.params import LatticeParams, PackingParams, SolveParams
    from lemsim.solver import LatticeSystem, bond_stiffness_of, rigid_body_modes

    pk = make_packing(PackingParams(n_particles=spheres, seed=1, dimension=3))
    params = LatticeParams(nodes_per_diameter=nd, rho_m=0.05, contact_gap=0.05)
    lat = build_lattice(pk.x, pk.radius, pk.box, params)
    p = SolveParams(kp_over_km=25.0, loading="compression", contact_law="bilateral")
    k = bond_stiffness_of(lat, p.class_stiffness())
    system = LatticeSystem(lat, k, -p.strain, "frictionless", "bench")
    eps = p.regularization * k[k > 0].min()
    a = full_matrix(upper_matrix(system.pattern, system.values(k, eps))).tocsr()
    node_free = system.free.reshape(-1, 3).all(axis=1)
    keep = np.repeat(node_free, 3)
    af, bf, xyz = a[keep][:, keep].tocsr(), system.rhs(k)[keep], lat.positions[node_free]
    np.savez(out, indptr=af.indptr, indices=af.indices, data=af.data, b=bf, xyz=xyz)
    t = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(af.tobsr(blocksize=(3, 3)), B=rigid_body_modes(xyz),
                                           symmetry="symmetric", strength="symmetric",
                                           max_coarse=500)  # fmt: skip
    setup = time.perf_counter() - t
    t = time.perf_counter()
    _, its, res = pcg(af, bf, ml.aspreconditioner(cycle="V").matvec, 1e-8, 2000, aim=1.0)
    print(
        f"{af.shape[0]} dofs, pyamg: set-up {setup:.1f} s, CG {its} iterations "
        f"{time.perf_counter() - t:.1f} s, relative residual {res:.1e}"
    )


def gamg(path: str) -> None:
    """Time PETSc's GAMG on the saved system, on every rank of ``mpiexec``."""
    import petsc4py

    petsc4py.init(sys.argv[:1])
    from petsc4py import PETSc

    comm = PETSc.COMM_WORLD
    z = np.load(path)
    indptr, indices, data, b, xyz = (z[k] for k in ("indptr", "indices", "data", "b", "xyz"))
    n = b.size
    a = PETSc.Mat().createAIJ(size=(n, n), bsize=3, comm=comm)
    a.setUp()
    lo, hi = a.getOwnershipRange()
    rows = indptr[lo : hi + 1] - indptr[lo]
    cols = indices[indptr[lo] : indptr[hi]].astype(PETSc.IntType)
    a.setPreallocationCSR((rows, cols))
    a.setValuesCSR(rows, cols, data[indptr[lo] : indptr[hi]])
    a.assemble()
    coords = PETSc.Vec().createMPI((hi - lo, n), bsize=3, comm=comm)
    coords.setArray(xyz.ravel()[lo:hi])
    a.setNearNullSpace(PETSc.NullSpace().createRigidBody(coords))
    x, rhs = a.createVecs()
    rhs.setArray(b[lo:hi])
    ksp = PETSc.KSP().create(comm)
    ksp.setOperators(a)
    ksp.setType("cg")
    ksp.getPC().setType("gamg")
    ksp.setTolerances(rtol=1e-8, max_it=2000)
    t = time.perf_counter()
    ksp.setUp()
    setup = time.perf_counter() - t
    t = time.perf_counter()
    ksp.solve(rhs, x)
    solve = time.perf_counter() - t
    its = ksp.getIterationNumber()
    r = rhs.duplicate()
    a.mult(x, r)
    r.aypx(-1.0, rhs)
    res = r.norm() / rhs.norm()
    for obj in (ksp, a, x, rhs, r, coords):
        obj.destroy()
    if comm.rank == 0:
        print(
            f"{n} dofs, PETSc GAMG on {comm.size} rank(s): set-up {setup:.1f} s, CG {its} "
            f"iterations {solve:.1f} s, relative residual {res:.1e}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="step", required=True)
    s = sub.add_parser("save")
    s.add_argument("--spheres", type=int, default=300)
    s.add_argument("--nd", type=int, default=8)
    s.add_argument("--out", default="system.npz")
    g = sub.add_parser("gamg")
    g.add_argument("file")
    args = ap.parse_args()
    if args.step == "save":
        save(args.spheres, args.nd, args.out)
    else:
        gamg(args.file)


if __name__ == "__main__":
    main()
