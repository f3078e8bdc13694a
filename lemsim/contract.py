"""The data contract checked on every read: what each kind of lemsim file must hold.

:func:`validate` runs on every file a command reads (through :func:`lemsim.io.read`), before
any work, so that a file edited by hand or written by a user's own code is refused with one
line naming the file, the variable or attribute, what was expected and the first offending
index, never with a traceback or a silently wrong result. The checks, in order:

1. **Structure.** Each variable the kind needs is present, with its dimensions, an integer
   or floating dtype, and the sizes those dimensions have elsewhere in the file.
2. **Values.** Floating variables are finite (the study files may hold NaN where their grid
   has no run); ranges (radii, stiffness ratios and thresholds > 0, fractions in [0, 1]);
   flag variables hold their codes; index variables point inside the dimension they index
   (-1 only where the contract says "none").
3. **Parameters.** The parameter attributes are re-validated by the frozen dataclass that
   made them (:mod:`lemsim.params`), so an attribute is held to exactly the rule of its CLI
   option.
4. **Consistency.** Attributes against arrays (counts, spacing, width, the lattice rows),
   and arrays against each other: nodes on the triangular lattice of the spacing, bonds
   joining neighbours and no void node, bond classes agreeing with the node phases and
   particles, bridges on matrix nodes only, the scalars of a run agreeing with each other.
   Run and fracture files hold no geometry (:mod:`lemsim.run`): their bond count must be
   that of the lattice their phases and rows give, and their bond-class counts those of the
   rebuilt bonds.

Each rule has a name (``Rule.name``) that the tests list one by one, corrupting a real file
in the way the rule guards against.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from lemsim.lattice import (
    BOND_NAMES,
    PHASE_NAMES,
    RUN_LATTICE_VARS,
    bond_classes,
    lattice_shape,
    node_positions,
    shape_of,
    solid_bonds,
)
from lemsim.params import (
    DemParams,
    FractureParams,
    LatticeParams,
    PackingParams,
    SegmentParams,
    SolveParams,
    ball_volume,
)
from lemsim.stress import NODE_CLASSES as NODE_CLASS_NAMES
from lemsim.stress import axial, on_axis

#: The flag codes of node phases, bond classes and node classes, and of 0/1 flags.
PHASES = tuple(range(len(PHASE_NAMES)))
BOND_CLASSES = tuple(range(len(BOND_NAMES)))
NODE_CLASSES = tuple(range(len(NODE_CLASS_NAMES)))
FLAG = (0, 1)
LOADINGS = SolveParams.CHOICES["loading"]
#: How a fracture run ended (the ``status`` attribute of a fracture file).
FRACTURE_STATUS = ("softened", "disconnected", "max_events")


class InputFileError(ValueError):
    """An input file is missing, unreadable, of the wrong kind or breaks the data contract."""


@dataclass(frozen=True)
class Var:
    """What one variable must hold.

    Parameters
    ----------
    dims
        Its dimensions, in order.
    dtype
        ``"f"`` a number (floating, or integer where no cell can be missing) or ``"i"``
        integer.
    finite
        Floating values must be finite (``False``: NaN allowed, where a grid has no run).
    lo, hi
        Inclusive bounds (``None``: unbounded).
    positive
        Values must be > 0.
    codes
        The flag values allowed.
    index_of
        The dimension whose positions the values index, ``[0, size)``.
    none
        With ``index_of``: -1 is allowed too (the contract's "none").
    optional
        May be absent (older files or optional outputs); checked when present.
    units, long_name
        The CF attributes the writers give the variable (units of lemsim's scales:
        ``d_mean`` the mean diameter, ``k_m`` the matrix bond stiffness).
    store
        The numpy dtype the writers store (``None``: the computed one).
    flags
        With ``codes``: their meanings, space separated (``flag_meanings``; the writers
        store the codes as ``flag_values``, int8).
    dims_3d, units_3d
        Its dimensions and units in a 3D file, where they differ (a volume's voxels, a
        grain's volume); ``None``: as in 2D.
    """

    dims: tuple[str, ...]
    dtype: str = "f"
    finite: bool = True
    lo: float | None = None
    hi: float | None = None
    positive: bool = False
    codes: tuple[int, ...] | None = None
    index_of: str | None = None
    none: bool = False
    optional: bool = False
    units: str = "1"
    long_name: str = ""
    store: str | None = None
    flags: str | None = None
    dims_3d: tuple[str, ...] | None = None
    units_3d: str | None = None

    def in_dimension(self, dimension: int) -> Var:
        """The declaration as a ``dimension``-D file holds the variable."""
        if dimension == 2:
            return self
        return dataclasses.replace(self, dims=self.dims_3d or self.dims,
                                   units=self.units_3d or self.units)  # fmt: skip

    def attrs(self) -> dict:
        """The variable's attributes as the writers store them."""
        out: dict = {"units": self.units}
        if self.flags is not None:
            out["flag_values"] = np.array(self.codes, dtype=np.int8)
            out["flag_meanings"] = self.flags
        out["long_name"] = self.long_name
        return out

    def variable(self, values: object) -> tuple[tuple[str, ...], np.ndarray, dict]:
        """``values`` as an xarray variable of this declaration: dims, data, attributes."""
        data = np.asarray(values)
        if self.store is not None:
            data = data.astype(self.store)
        return self.dims, data, self.attrs()


def layout(declared: dict[str, Var], values: dict[str, object], dimension: int = 2) -> dict:
    """The variables ``values`` (name to array) as declared, in the order given.

    The writers build their files with it, so a variable's dims, stored dtype, units and
    long name come from its one declaration here, which :func:`validate` also checks;
    ``dimension`` picks a 3D file's dims and units (:meth:`Var.in_dimension`).
    """
    return {name: declared[name].in_dimension(dimension).variable(v)
            for name, v in values.items()}  # fmt: skip


#: Units of the stresses and forces in the files: lemsim's scales, k_m and the mean diameter.
STRESS_UNITS = "k_m d_mean-1"
FORCE_UNITS = "k_m d_mean"


def _along_z(declared: dict[str, Var]) -> dict[str, Var]:
    """``declared`` (named on the 2D axis, ``yy``) and its 3D twins (``zz``).

    The axial quantities are named after the loading axis (:func:`lemsim.stress.axial`); a
    file holds the set of its own dimension (checked by its kind's rule).
    """
    twins = {
        on_axis(name, "zz"): dataclasses.replace(
            var, dims=tuple(on_axis(d, "zz") for d in var.dims),
            long_name=on_axis(var.long_name, "zz"))
        for name, var in declared.items()
    }  # fmt: skip
    return {**declared, **twins}


def _f(*dims: str, **kw) -> Var:
    return Var(tuple(dims), "f", **kw)


def _i(*dims: str, **kw) -> Var:
    return Var(tuple(dims), "i", **kw)


_LENGTH = {"units": "d_mean"}

LATTICE_VARS: dict[str, Var] = {
    "node_x": _f("node", **_LENGTH, long_name="node x"),
    "node_y": _f("node", **_LENGTH, long_name="node y"),
    "node_z": _f("node", optional=True, **_LENGTH, long_name="node z (3D: the loading axis)"),
    "node_phase": _i("node", codes=PHASES, flags=" ".join(PHASE_NAMES), long_name="node phase"),
    "node_particle": _i("node", index_of="particle", none=True, store="int32",
                        long_name="particle id of particle nodes, -1 for others"),
    "node_bridge": _i("node", "pair", index_of="particle", none=True, store="int32",
                      long_name="bridge (p, q), p < q, of matrix nodes (their two nearest "
                      "particles), -1 for others"),
    "node_d2": _f("node", finite=False, optional=True, **_LENGTH, long_name="distance to the "
                  "second-nearest particle surface (void candidates)"),
    "bond_i": _i("bond", index_of="node", store="int32", long_name="first node of the bond"),
    "bond_j": _i("bond", index_of="node", store="int32", long_name="second node of the bond"),
    "bond_class": _i("bond", codes=BOND_CLASSES, flags=" ".join(BOND_NAMES),
                     long_name="bond class"),
    "particle_x": _f("particle", **_LENGTH, long_name="centre x"),
    "particle_y": _f("particle", **_LENGTH, long_name="centre y"),
    "particle_z": _f("particle", optional=True, **_LENGTH, long_name="centre z (3D)"),
    "particle_radius": _f("particle", positive=True, **_LENGTH, long_name="radius"),
    "particle_source": _i("particle", lo=0, optional=True, store="int32",
                          long_name="packing particle it is an image of"),
}  # fmt: skip
LATTICE_ATTRS = ("spacing", "rho_m", "width", "height", "nx", "ny")

_STRESS = {"units": STRESS_UNITS}
_FORCE = {"units": FORCE_UNITS}
_GRAIN_SIGMA = {
    **{
        c: f"grain-averaged stress {c}, tension positive"
        for c in ("xx", "yy", "xy", "zz", "yz", "xz")
    },
    "1": "largest principal grain stress",
    "2": "second principal grain stress (the smallest in 2D)",
    "3": "smallest principal grain stress (3D)",
}

RUN_VARS: dict[str, Var] = {
    "u_x": _f("node", **_LENGTH, long_name="node displacement x"),
    "u_y": _f("node", **_LENGTH, long_name="node displacement y"),
    "u_z": _f("node", optional=True, **_LENGTH, long_name="node displacement z (3D)"),
    "sigma_xx": _f("node", **_STRESS, long_name="Moreau node stress xx, tension positive"),
    "sigma_yy": _f("node", **_STRESS, long_name="Moreau node stress yy, tension positive"),
    **{f"sigma_{c}": _f("node", optional=True, **_STRESS,
                        long_name=f"Moreau node stress {c}{', tension positive' * (c == 'zz')} "
                        "(3D)") for c in ("zz", "yz", "xz")},
    "sigma_xy": _f("node", **_STRESS, long_name="Moreau node stress xy"),
    "node_class": _i("node", codes=NODE_CLASSES, flags=" ".join(NODE_CLASS_NAMES),
                     long_name="node class for the stress distributions"),
    "node_loaded": _i("node", codes=FLAG, optional=True, store="int8",
                      flags="unloaded loaded",
                      long_name="node connected to both platens through active bonds"),
    "bond_force": _f("bond", **_FORCE, long_name="axial bond force N, tension positive"),
    "bond_active": _i("bond", codes=FLAG, store="int8", flags="inactive active",
                      long_name="bond carries load (not an open contact, in the loaded part)"),
    "contact_p": _i("contact", index_of="particle", store="int32",
                    long_name="first particle of the pair (p < q)"),
    "contact_q": _i("contact", index_of="particle", store="int32",
                    long_name="second particle of the pair"),
    "f_n": _f("contact", **_FORCE, long_name="normal force of q on p, compression positive"),
    "f_t": _f("contact", **_FORCE, long_name="tangential force of q on p along the normal "
              "turned by +90 degrees (3D: its magnitude)"),
    "branch_x": _f("contact", optional=True, **_LENGTH, long_name="branch vector c_q - c_p, x"),
    "branch_y": _f("contact", optional=True, **_LENGTH, long_name="branch vector c_q - c_p, y"),
    "branch_z": _f("contact", optional=True, **_LENGTH, long_name="branch vector c_q - c_p, z"),
    "normal_x": _f("contact", lo=-1.0 - 1e-9, hi=1.0 + 1e-9, optional=True,
                   long_name="unit normal from p to q, x (line of centres of disks; contact "
                   "geometry of grains of any shape)"),
    "normal_y": _f("contact", lo=-1.0 - 1e-9, hi=1.0 + 1e-9, optional=True,
                   long_name="unit normal from p to q, y"),
    "normal_z": _f("contact", lo=-1.0 - 1e-9, hi=1.0 + 1e-9, optional=True,
                   long_name="unit normal from p to q, z"),
    "grain_area": _f("particle", lo=0.0, optional=True, units="d_mean2", units_3d="d_mean3",
                     long_name="grain area n_p V (3D: volume; 0: no node in the sample)"),
    **{f"grain_sigma_{c}": _f("particle", optional=True, **_STRESS, long_name=name)
       for c, name in _GRAIN_SIGMA.items()},
    "grain_load_share": _f("particle", optional=True, long_name="A_p sigma^p_yy over the "
                           "sample's sum_i V sigma^i_yy"),
    "matrix_area": _f(lo=0.0, optional=True, units="d_mean2", long_name="matrix area"),
    **{f"matrix_sigma_{c}": _f(optional=True, **_STRESS,
                               long_name=f"matrix-averaged stress {c}")
       for c in ("xx", "yy", "xy", "zz", "yz", "xz")},
    "matrix_load_share": _f(optional=True, long_name="A_m sigma^m_yy over the sample's "
                            "sum_i V sigma^i_yy"),
    "force_mismatch": _f("contact", lo=0.0, optional=True, **_FORCE,
                         long_name="action-reaction difference |F(q on p) + F(p on q)| of "
                         "the two readings"),
    **_along_z({
        "macro_stress_yy": _f(optional=True, **_STRESS, long_name="macroscopic stress F_top / "
                              "W (3D: over the cells' cross-section, zz)"),
        "macro_strain_yy": _f(optional=True, long_name="imposed strain, tension positive"),
    }),
    "effective_modulus": _f(**_STRESS, long_name="F_top / (W strain)"),
    "solver_residual": _f(lo=0.0, long_name="out-of-balance force over the norm of the "
                          "platen reactions"),
    "active_set_iterations": _i(lo=0, store="int32",
                                long_name="semismooth Newton (active-set) iterations"),
}  # fmt: skip

FRACTURE_VARS: dict[str, Var] = {
    "event_load_factor": _f("event", lo=0.0, optional=True, long_name="load factor lambda: "
                            "multiple of the unit strain at the break"),
    "event_strain": _f("event", long_name="macroscopic strain at the break, tension positive"),
    "event_stress": _f("event", **_STRESS, long_name="macroscopic stress F_top / W at the "
                       "break, tension positive"),
    "event_stress_after": _f("event", optional=True, **_STRESS, long_name="macroscopic "
                             "stress at the same strain once the bond broke"),
    "event_bond": _i("event", index_of="bond", store="int32",
                     long_name="index of the bond that broke or stepped down a tooth"),
    "event_tooth": _i("event", lo=1, optional=True, store="int16", long_name="teeth the "
                      "bond has stepped down after the event (teeth: broken)"),
    "event_class": _i("event", codes=BOND_CLASSES, store="int8", flags=" ".join(BOND_NAMES),
                      long_name="class of the broken bond"),
    "event_mode": _i("event", codes=FLAG, optional=True, store="int8",
                     flags="tension compression",
                     long_name="threshold reached: tension or compression"),
    "event_force": _f("event", optional=True, **_FORCE, long_name="axial force of the bond "
                      "at the break, tension positive"),
    "event_x": _f("event", optional=True, units="d_mean", long_name="bond midpoint x"),
    "event_y": _f("event", optional=True, units="d_mean", long_name="bond midpoint y"),
    "event_z": _f("event", optional=True, units="d_mean", long_name="bond midpoint z (3D)"),
    "event_contacts_changed": _i("event", lo=0, optional=True, store="int32",
                                 long_name="contacts opened or closed by the break"),
    "event_residual": _f("event", lo=0.0, optional=True, long_name="out-of-balance force "
                         "over the norm of the platen reactions after the break"),
    "event_cg_iterations": _i("event", lo=0, optional=True, store="int32",
                              long_name="CG iterations of the equilibrium after the break "
                              "(the iterative path only)"),
    "bond_broken": _i("bond", codes=FLAG, store="int8", flags="intact broken",
                      long_name="bond broken by the end"),
    "bond_break_event": _i("bond", index_of="event", none=True, optional=True, store="int32",
                           long_name="event that broke the bond, -1 if intact"),
    "bond_tooth": _i("bond", lo=0, optional=True, store="int16", long_name="teeth the bond "
                     "has stepped down by the end (teeth: broken)"),
    "broken_fraction": _f("bond_class", lo=0.0, hi=1.0, long_name="fraction of the bonds of "
                          "each class broken by the end"),
    "broken_count": _i("bond_class", lo=0, optional=True, store="int32",
                       long_name="broken bonds of each class"),
    "peak_stress": _f(**_STRESS, long_name="strength: stress at the peak of the response, "
                      "signed"),
    "peak_strain": _f(long_name="strain at the peak of the response, signed"),
    "effective_modulus": _f(**_STRESS, long_name="initial modulus F_top / (W strain) of the "
                            "intact sample"),
}  # fmt: skip

PACKING_VARS: dict[str, Var] = {
    "x": _f("particle", **_LENGTH, long_name="centre x"),
    "y": _f("particle", **_LENGTH, long_name="centre y"),
    "z": _f("particle", optional=True, **_LENGTH, long_name="centre z (spheres)"),
    "radius": _f("particle", positive=True, **_LENGTH, long_name="radius"),
    "rattler": _i("particle", codes=FLAG, optional=True, store="int8",
                  flags="load_bearing rattler",
                  long_name="rattler flag (too few contacts to be stable)"),
    "n_contacts": _i("particle", lo=0, optional=True, store="int32",
                     long_name="number of contacts (overlap > 0)"),
}  # fmt: skip

#: Steps between two entries of a dem file's ``convergence`` record.
REPORT_EVERY = 1000
_DEM_FORCE = {"units": "k_n d_mean"}
DEM_VARS: dict[str, Var] = {
    "contact_p": _i("contact", index_of="particle", store="int32",
                    long_name="first particle of the pair (p < q)"),
    "contact_q": _i("contact", index_of="particle", store="int32",
                    long_name="second particle of the pair"),
    "branch_x": _f("contact", optional=True, **_LENGTH, long_name="c_q - c_p, x"),
    "branch_y": _f("contact", optional=True, **_LENGTH, long_name="c_q - c_p, y"),
    "f_n": _f("contact", **_DEM_FORCE, long_name="normal force of q on p, compression positive"),
    "f_t": _f("contact", **_DEM_FORCE, long_name="tangential force of q on p along the normal "
              "turned by +90 degrees"),
    "contact_bonded": _i("contact", codes=FLAG, optional=True, store="int8",
                         long_name="bond intact"),
    "contact_sliding": _i("contact", codes=FLAG, optional=True, store="int8",
                          long_name="reached the Coulomb limit at some step"),
    "particle_x": _f("particle", optional=True, **_LENGTH, long_name="centre x"),
    "particle_y": _f("particle", optional=True, **_LENGTH, long_name="centre y"),
    "particle_radius": _f("particle", positive=True, optional=True, **_LENGTH,
                          long_name="radius"),
    "u_x": _f("particle", optional=True, **_LENGTH, long_name="displacement x"),
    "u_y": _f("particle", optional=True, **_LENGTH, long_name="displacement y"),
    "theta": _f("particle", optional=True, units="rad", long_name="rotation"),
    "convergence": _f("report", finite=False, optional=True,
                      long_name=f"unbalanced-force ratio every {REPORT_EVERY} steps"),
    "macro_stress_yy": _f(units="k_n", long_name="F_top / W"),
    "macro_strain_yy": _f(long_name="imposed strain, tension positive"),
    "effective_modulus": _f(optional=True, units="k_n", long_name="F_top / (W strain)"),
    "unbalanced_force_ratio": _f(lo=0.0, optional=True, long_name="largest net force on a "
                                 "free dof over the mean |f_n| (static: relative residual)"),
}  # fmt: skip

GRAINS_VARS: dict[str, Var] = {
    "label": _i("row", "col", lo=0, store="int32", dims_3d=("plane", "row", "col"),
                long_name="grain label of each pixel (3D: voxel), 0 pore (row 0 at the top of "
                "the image; 3D: plane 0 at the bottom of the volume)"),
    # gray levels, drawn by the figures only
    "image": _i("row", "col", optional=True, dims_3d=("plane", "row", "col"),
                long_name="the segmented image, gray"),
    "grain_area": _f("grain", positive=True, units="d_mean2", units_3d="d_mean3",
                     long_name="grain area (3D: volume)"),
    "grain_x": _f("grain", **_LENGTH, long_name="centroid x"),
    "grain_y": _f("grain", **_LENGTH, long_name="centroid y (up)"),
    "grain_z": _f("grain", optional=True, **_LENGTH, long_name="centroid z (3D)"),
    "grain_diameter": _f("grain", positive=True, **_LENGTH,
                         long_name="equivalent diameter sqrt(4 A / pi) (3D: (6 V / pi)^(1/3))"),
    "grain_aspect_ratio": _f("grain", lo=1.0 - 1e-9, optional=True,
                             long_name="major over minor axis of the inertia ellipse "
                             "(3D: ellipsoid)"),
    "grain_on_edge": _i("grain", codes=FLAG, optional=True, store="int8",
                        flags="inside cut_by_border", long_name="grain touches the image border"),
    "grain_n_contacts": _i("grain", lo=0, optional=True, store="int32",
                           long_name="grains sharing a pixel edge with it"),
    "grain_source_label": _i("grain", lo=1, optional=True, store="int64",
                             long_name="the grain's label in the input image"),
}  # fmt: skip

_STUDY_GRID = ("rho_m", "kp_over_km", "loading", "seed")
#: The grain-stress pdf of a summary merges this many sigma_yy bins into one (hundreds of
#: grains, not hundreds of thousands of nodes).
GRAIN_BIN_MERGE = 4
_FORCE_RATIOS = ("f_n", "f_t", "f_t_over_f_n")
SUMMARY_VARS: dict[str, Var] = {
    **_along_z({
        "pdf_sigma_yy": _f(*_STUDY_GRID, "node_class", "bin_sigma_yy", lo=0.0, optional=True,
                           long_name="pdf of sigma_yy / sigma_bar over the non-void nodes of "
                           "each class (integrates to the fraction inside the bins)"),
        "count_sigma_yy": _f(*_STUDY_GRID, "node_class", lo=0, finite=False, optional=True,
                             long_name="nodes of each class"),
        "moment_sigma_yy": _f(*_STUDY_GRID, "node_class", "moment", optional=True,
                              long_name="mean, standard deviation, skewness of sigma_yy / "
                              "sigma_bar, and the fraction above 3"),
        "macro_stress_yy": _f(*_STUDY_GRID, optional=True, **_STRESS, long_name="F_top / W"),
        "pdf_grain_sigma_yy": _f(*_STUDY_GRID, "bin_grain_sigma_yy", lo=0.0, optional=True,
                                 long_name="pdf of the grain-averaged sigma^p_yy over its mean "
                                 f"over the grains (bins of {GRAIN_BIN_MERGE} sigma_yy bins: "
                                 "grains are few)"),
        "moment_grain_sigma_yy": _f(*_STUDY_GRID, "moment", optional=True, long_name="mean, "
                                    "standard deviation, skewness of sigma^p_yy / "
                                    "<sigma^p_yy>, and the fraction above 3"),
    }),
    "effective_modulus": _f(*_STUDY_GRID, **_STRESS, long_name="F_top / (W strain)"),
    "sigma_bar_over_macro": _f(*_STUDY_GRID, optional=True,
                               long_name="lattice mean stress over F_top / W"),
    "rho_m_obtained": _f(*_STUDY_GRID, lo=0.0, hi=1.0, optional=True,
                         long_name="matrix fraction of the lattice"),
    **{f"pdf_{n}": _f(*_STUDY_GRID, f"bin_{n}", finite=False, optional=True,
                      long_name=f"pdf of the lattice pair forces, {n} (normalized by <f_n>)")
       for n in _FORCE_RATIOS},
}  # fmt: skip
_METHOD = ("method",)
COMPARISON_VARS: dict[str, Var] = {
    **{key: var for n in _FORCE_RATIOS for key, var in (
        (f"pdf_{n}", _f("method", f"bin_{n}", lo=0.0,
                        long_name=f"pdf of {n} (normalized by <f_n>)")),
        (f"ks_{n}", _f(lo=0.0, hi=1.0, long_name=f"Kolmogorov-Smirnov distance, {n}")),
        (f"ks_pvalue_{n}", _f(lo=0.0, hi=1.0, optional=True,
                              long_name=f"two-sample KS p-value, {n}")),
    )},
    "mean_ft_over_fn": _f(*_METHOD, optional=True,
                          long_name="mean |f_t| / f_n over pairs in compression"),
    "median_ft_over_fn": _f(*_METHOD, optional=True,
                            long_name="median |f_t| / f_n over pairs in compression"),
    "correlation_f_n": _f(finite=False, optional=True,
                          long_name="Pearson correlation of f_n, pair by pair"),
    "tail_beta": _f(*_METHOD, finite=False, optional=True, long_name="beta of P(f) ~ "
                    "exp(-beta f/<f>) on [1, 3] <f>, pairs in compression normalized by their "
                    "mean"),
    "tension_fraction": _f(*_METHOD, lo=0.0, hi=1.0, optional=True,
                           long_name="fraction of the shared pairs in tension (f_n < 0)"),
    "tail_r2": _f(*_METHOD, finite=False, optional=True,
                  long_name="r^2 of the exponential tail fit"),
}  # fmt: skip
#: The study: the summaries on the grid (NaN where it has no run) and the force comparisons
#: on their loadings, ``comparison_`` names.
STUDY_VARS: dict[str, Var] = {
    **{name: dataclasses.replace(var, finite=False) for name, var in SUMMARY_VARS.items()},
    **{f"comparison_{name}": dataclasses.replace(var, dims=("comparison_loading", *var.dims),
                                                 finite=False, optional=True)
       for name, var in COMPARISON_VARS.items()},
    "comparison_n_shared_pairs": _f("comparison_loading", lo=0, finite=False, optional=True,
                                    long_name="pairs shared by the lattice and the DEM run"),
}  # fmt: skip
_FRACTURE_GRID = ("rho_m", "tension_pm", "loading", "seed")
#: The fracture study: the fracture files' scalars (:data:`FRACTURE_VARS`) on the grid, and
#: three of its own.
FRACTURE_STUDY_VARS: dict[str, Var] = {
    **{name: dataclasses.replace(FRACTURE_VARS[name], dims=(*_FRACTURE_GRID,
                                 *FRACTURE_VARS[name].dims), dtype="f", finite=False,
                                 optional=name in ("broken_count", "peak_strain"))
       for name in ("broken_fraction", "broken_count", "peak_stress", "peak_strain",
                    "effective_modulus")},
    "n_events": _f(*_FRACTURE_GRID, finite=False, optional=True, store="int32",
                   long_name="events: breaks and teeth"),
    "rho_m_obtained": _f(*_FRACTURE_GRID, finite=False, optional=True,
                         long_name="matrix fraction of the lattice"),
    "strength_over_modulus": _f(*_FRACTURE_GRID, finite=False, optional=True,
                                long_name="peak stress over the initial modulus (an "
                                "equivalent peak strain)"),
}  # fmt: skip

_LADDER = ("contact_gap", "nodes_per_diameter")
_FRACTURE_LADDER = (*_LADDER, "critical_distance", "teeth", *_FRACTURE_GRID)
_DEM_LADDER = (*_LADDER, "comparison_loading")
#: The observables of ``convergence.nc`` (each with its ``_seed_mean``, ``_seed_std``,
#: ``_last_change``, ``_limit`` and ``_order``, named after it: :mod:`lemsim.convergence`).
CONVERGENCE_VARS: dict[str, Var] = {
    "effective_modulus": _f(*_LADDER, *_STUDY_GRID, finite=False, optional=True, **_STRESS,
                            long_name="effective modulus F_top / (W eps)"),
    **_along_z({
        "sigma_yy_width": _f(*_LADDER, *_STUDY_GRID, finite=False, lo=0.0, optional=True,
                             long_name="standard deviation of sigma_yy / sigma_bar, non-void "
                             "nodes"),
        "sigma_yy_tail": _f(*_LADDER, *_STUDY_GRID, finite=False, lo=0.0, hi=1.0, optional=True,
                            long_name="fraction of non-void nodes with sigma_yy above 3 "
                            "sigma_bar"),
    }),
    "fracture_peak_stress": _f(*_FRACTURE_LADDER, finite=False, optional=True, **_STRESS,
                               long_name="strength: |macroscopic stress| at the peak"),
    "fracture_peak_strain": _f(*_FRACTURE_LADDER, finite=False, optional=True,
                               long_name="|macroscopic strain| at the peak stress"),
    "fracture_n_events": _f(*_FRACTURE_LADDER, finite=False, lo=0.0, optional=True,
                            long_name="events: bonds broken or stepped down a tooth"),
    "fracture_broken_fraction": _f(*_FRACTURE_LADDER, "bond_class", finite=False, lo=0.0,
                                   hi=1.0, optional=True,
                                   long_name="broken fraction of each bond class"),
    "fracture_debonded_grains": _f(*_FRACTURE_LADDER, finite=False, lo=0.0, hi=1.0,
                                   optional=True, long_name="fraction of the grains with a "
                                   "broken interface bond"),
    "dem_ks_f_n": _f(*_DEM_LADDER, finite=False, lo=0.0, hi=1.0, optional=True,
                     long_name="KS distance lattice-DEM, f_n / <f_n>"),
    "dem_ks_f_t": _f(*_DEM_LADDER, finite=False, lo=0.0, hi=1.0, optional=True,
                     long_name="KS distance lattice-DEM, f_t / <f_n>"),
    "dem_ks_f_t_over_f_n": _f(*_DEM_LADDER, finite=False, lo=0.0, hi=1.0, optional=True,
                              long_name="KS distance lattice-DEM, |f_t| / f_n"),
    "dem_tail_beta": _f(*_DEM_LADDER, "method", finite=False, optional=True,
                        long_name="beta of P(f_n) ~ exp(-beta f_n / <f_n>) on [1, 3]"),
    "dem_tension_fraction": _f(*_DEM_LADDER, "method", finite=False, lo=0.0, hi=1.0,
                               optional=True, long_name="fraction of the shared pairs in "
                               "tension"),
}  # fmt: skip


@dataclass(frozen=True)
class Rule:
    """A consistency rule: its name (listed by the tests) and the check raising on failure."""

    name: str
    check: Callable[[_File], None]


class _File:
    """A dataset being validated, with the helpers that raise the contract's one-line error."""

    def __init__(self, ds: xr.Dataset, path: str | Path, kind: str) -> None:
        self.ds = ds
        self.path = Path(path)
        self.kind = kind

    def fail(self, what: str, expected: str, got: object = None, index: object = None) -> None:
        at = "" if index is None else f" at index {index}"
        tail = "" if got is None else f", got {got}{at}"
        raise InputFileError(f"{self.path}: {self.kind} file, {what}: expected {expected}{tail}")

    def missing(self, what: str) -> None:
        raise InputFileError(f"{self.path}: {self.kind} file lacks the {what}")

    def values(self, name: str) -> np.ndarray:
        return self.ds[name].values

    # A file without geometry (run, fracture): its bonds and their classes, rebuilt from the
    # phases, particles and rows once for every rule that needs them.
    @functools.cached_property
    def rebuilt_bonds(self) -> tuple[np.ndarray, np.ndarray]:
        return solid_bonds(shape_of(self.ds), self.values("node_phase"))

    @functools.cached_property
    def rebuilt_classes(self) -> np.ndarray:
        phase, part = self.values("node_phase"), self.values("node_particle")
        return bond_classes(phase, part, *self.rebuilt_bonds)

    def size(self, dim: str) -> int:
        return int(self.ds.sizes.get(dim, 0))

    def attr(self, name: str) -> object:
        if name not in self.ds.attrs:
            self.missing(f"attribute {name!r}")
        return self.ds.attrs[name]

    def number(self, name: str, positive: bool = False, integer: bool = False) -> float:
        value = self.attr(name)
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, (bool, np.bool_)
        )
        ok = ok and math.isfinite(float(value)) and (not integer or float(value).is_integer())
        if not ok or (positive and float(value) <= 0):
            kind = "an integer" if integer else "a finite number"
            self.fail(f"attribute {name!r}", kind + (" > 0" if positive else ""), _r(value))
        return int(value) if integer else float(value)

    def mismatch(
        self,
        what: str,
        expected: str | np.ndarray | Callable[[int], object],
        mask: np.ndarray,
        got: np.ndarray,
    ) -> None:
        """Fail at the first True of ``mask``, quoting ``expected`` and ``got`` there.

        ``expected`` is one text for every entry, an array, or a function of the index
        (evaluated only on failure, so that large files pay for no text).
        """
        bad = np.flatnonzero(mask)
        if bad.size:
            k = int(bad[0])
            if callable(expected):
                text = str(expected(k))
            elif isinstance(expected, str):
                text = expected
            else:
                text = _show(expected[k])
            self.fail(what, text, _show(got[k]), k)


def plain(value: object) -> object:
    """A netCDF attribute's value as plain Python.

    A numpy scalar becomes the number it holds, an array a (nested) list; anything else is
    returned as it is.
    """
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _r(value: object) -> str:
    return repr(plain(value))


def _show(value: object) -> str:
    return _r(np.asarray(value))


def _first(mask: np.ndarray) -> tuple[int, ...] | int:
    index = np.argwhere(mask)[0]
    return int(index[0]) if index.size == 1 else tuple(int(i) for i in index)


def _check_var(f: _File, name: str, spec: Var) -> None:
    ds = f.ds
    if name not in ds.variables:
        if spec.optional:
            return
        f.missing(f"variable {name!r} (dims {spec.dims})")
    da = ds[name]
    if da.dims != spec.dims:
        f.fail(f"variable {name!r}", f"dims {spec.dims}", da.dims)
    kind = da.dtype.kind
    if spec.dtype == "i" and kind not in "iu":
        f.fail(f"variable {name!r}", "an integer dtype", da.dtype)
    if spec.dtype == "f" and kind not in "fiu":
        f.fail(f"variable {name!r}", "a floating dtype", da.dtype)
    v = da.values
    if spec.dtype == "f" and kind == "f":
        if spec.finite:
            bad = ~np.isfinite(v)
            if bad.any():
                f.fail(f"variable {name!r}", "finite values", _show(v[bad][0]), _first(bad))
        else:  # NaN marks a grid point without a run: no bound applies to it
            v = np.where(np.isnan(v), 0.0 if spec.lo is None else spec.lo, v)
    bounds = []
    if spec.positive:
        bounds.append((v <= 0, "values > 0"))
    if spec.lo is not None:
        bounds.append((v < spec.lo, f"values >= {spec.lo}"))
    if spec.hi is not None:
        bounds.append((v > spec.hi, f"values <= {spec.hi}"))
    for bad, expected in bounds:
        if bad.any():
            f.fail(f"variable {name!r}", expected, _show(v[bad][0]), _first(bad))
    if spec.codes is not None:
        bad = ~np.isin(v, spec.codes)
        if bad.any():
            f.fail(f"variable {name!r}", f"one of the codes {list(spec.codes)}",
                   _show(v[bad][0]), _first(bad))  # fmt: skip
    if spec.index_of is not None:
        n = f.size(spec.index_of)
        lo = -1 if spec.none else 0
        bad = (v < lo) | (v >= n)
        if bad.any():
            none = " or -1 (none)" if spec.none else ""
            f.fail(f"variable {name!r}", f"{spec.index_of} indices in [0, {n}){none}",
                   _show(v[bad][0]), _first(bad))  # fmt: skip


def _params(f: _File, cls: type, none: str = "") -> object:
    """Re-validate the parameter attributes through the dataclass that wrote them.

    ``none`` is the text the file holds for a parameter left at None (the default rule).
    """
    kwargs = {}
    for field in dataclasses.fields(cls):
        if field.name not in f.ds.attrs:
            f.missing(f"attribute {field.name!r} (a parameter of {cls.__name__})")
        value = f.ds.attrs[field.name]
        kwargs[field.name] = None if none and isinstance(value, str) and value == none else value
    return _construct(f, cls, kwargs)


def _construct(f: _File, cls: type, kwargs: dict) -> object:
    """Build ``cls`` from attribute values; its own validation names the bad one."""
    clean = {key: plain(value) for key, value in kwargs.items()}
    try:
        return cls(**clean)
    except (ValueError, TypeError) as exc:
        name, _, expected = str(exc).partition(": expected ")
        f.fail(f"attribute {name!r}", expected or str(exc))


# --- consistency rules ------------------------------------------------------------------


def _lattice_rows(f: _File) -> None:
    spacing = f.number("spacing", positive=True)
    three = _dimension(f, "particle_z") == 3
    names = ("nx", "ny", "nz") if three else ("nx", "ny")
    sides = ("width", "depth", "height") if three else ("width", "height")
    shape = tuple(f.number(name, integer=True) for name in names)
    size = tuple(f.number(side, positive=True) for side in sides)
    if math.prod(shape) != f.size("node"):
        f.fail(f"attributes {', '.join(map(repr, names))}",
               f"{' * '.join(names)} = the node count {f.size('node')}",
               f"{' * '.join(map(str, shape))} = {math.prod(shape)}")  # fmt: skip
    expect = lattice_shape(size, spacing)
    if shape != expect:
        f.fail(
            f"attributes {', '.join(map(repr, sides))}",
            f"the sample of {', '.join(f'{n} = {v}' for n, v in zip(names, shape, strict=True))}"
            f" nodes at spacing {spacing:g} ({', '.join(names)} = {expect} for it)",
            " x ".join(f"{v:g}" for v in size),
        )
    if "nodes_per_diameter" in f.ds.attrs:
        nd = f.number("nodes_per_diameter", integer=True)
        if not math.isclose(spacing, 1.0 / nd, rel_tol=1e-12):
            f.fail("attribute 'spacing'", f"1 / nodes_per_diameter = {1.0 / nd:.12g}",
                   _r(spacing))  # fmt: skip


def _lattice_positions(f: _File) -> None:
    if ("node_z" in f.ds) != ("nz" in f.ds.attrs):
        f.fail("variable 'node_z'", "present exactly when the attribute 'nz' is (3D)",
               "present" if "node_z" in f.ds else "absent")  # fmt: skip
    spacing = float(f.ds.attrs["spacing"])
    pos = node_positions(shape_of(f.ds), spacing)
    for a, name in enumerate(("node_x", "node_y", "node_z")[: pos.shape[1]]):
        got, expected = f.values(name), pos[:, a]
        f.mismatch(f"variable {name!r} (the node on the lattice row, spacing {spacing:g})",
                   expected, np.abs(got - expected) > 1e-9 * spacing, got)  # fmt: skip


def _lattice_bonds(f: _File) -> None:
    bi, bj = f.values("bond_i"), f.values("bond_j")
    f.mismatch("variable 'bond_j' (bond_i < bond_j)", bi + 1, bj <= bi, bj)
    names = [name for name in ("node_x", "node_y", "node_z") if name in f.ds]
    length = functools.reduce(np.hypot, [f.values(n)[bj] - f.values(n)[bi] for n in names])
    spacing = float(f.ds.attrs["spacing"])
    # The 3D lattice's second neighbours are sqrt(2) spacings away.
    far = (len(names) == 3) & (np.abs(length - math.sqrt(2.0) * spacing) <= 1e-6 * spacing)
    f.mismatch(f"variable 'bond_j' (a neighbour of bond_i, at the spacing {spacing:g}"
               f"{' or sqrt(2) times it' if len(names) == 3 else ''})",
               f"{spacing:g}", (np.abs(length - spacing) > 1e-6 * spacing) & ~far,
               length)  # fmt: skip
    phase = f.values("node_phase")
    end_phase = np.minimum(phase[bi], phase[bj])
    f.mismatch("variable 'bond_i' (no bond ends on a void node)",
               "both ends of phase 1 or 2, lowest end phase", end_phase == 0,
               end_phase)  # fmt: skip


def _lattice_classes(f: _File) -> None:
    _particle_ids(f)
    phase, part = f.values("node_phase"), f.values("node_particle")
    bridge = f.values("node_bridge")
    is_m = phase == 2
    ok_m = (bridge[:, 0] >= 0) & (bridge[:, 0] < bridge[:, 1])
    ok_other = (bridge == -1).all(axis=1)
    f.mismatch("variable 'node_bridge' (a pair p < q on matrix nodes, (-1, -1) elsewhere)",
               lambda k: "p < q" if is_m[k] else "[-1, -1]", np.where(is_m, ~ok_m, ~ok_other),
               bridge)  # fmt: skip
    bi, bj, cls = f.values("bond_i"), f.values("bond_j"), f.values("bond_class")
    expected = bond_classes(phase, part, bi, bj)
    f.mismatch("variable 'bond_class' (the class its end nodes give)", expected,
               cls != expected, cls)  # fmt: skip


def _run_bonds(f: _File) -> None:
    bi, _ = f.rebuilt_bonds
    if bi.size != f.size("bond"):
        f.fail("dimension 'bond'", f"{bi.size} (the lattice's bonds with no void end, from "
               "node_phase, nx and ny)", f.size("bond"))  # fmt: skip


def _particle_ids(f: _File) -> None:
    phase, part = f.values("node_phase"), f.values("node_particle")
    is_p = phase == 1
    f.mismatch("variable 'node_particle' (a particle id on particle nodes, -1 elsewhere)",
               lambda k: "a particle id" if is_p[k] else "-1", is_p != (part >= 0),
               part)  # fmt: skip


def _run_counts(f: _File) -> None:
    _counts(f, f.rebuilt_classes)


def _lattice_counts(f: _File) -> None:
    _counts(f, f.values("bond_class"))


def _counts(f: _File, cls: np.ndarray) -> None:
    if "n_particles" in f.ds.attrs and f.number("n_particles", integer=True) != f.size("particle"):
        f.fail("attribute 'n_particles'", f"the particle count {f.size('particle')}",
               f.ds.attrs["n_particles"])  # fmt: skip
    for code, name in enumerate(("p", "m", "pm", "pp")):
        key = f"n_bonds_{name}"
        if key in f.ds.attrs and f.number(key, integer=True) != int(np.sum(cls == code)):
            f.fail(f"attribute {key!r}", f"the count of class-{name} bonds "
                   f"{int(np.sum(cls == code))}", f.ds.attrs[key])  # fmt: skip
    n_matrix = int(np.sum(f.values("node_phase") == 2))
    rho = f.number("rho_m")
    if not math.isclose(rho, n_matrix / f.size("node"), rel_tol=1e-9, abs_tol=1e-15):
        f.fail("attribute 'rho_m'", f"the matrix node fraction {n_matrix / f.size('node'):.9g}",
               _r(rho))  # fmt: skip


def _lattice_params(f: _File) -> None:
    if "nodes_per_diameter" not in f.ds.attrs:
        return
    rho = str(f.ds.attrs.get("rho_m_requested", "max"))
    if rho != "max":
        try:
            rho = float(rho)
        except ValueError:
            f.fail("attribute 'rho_m_requested'", "a number or 'max'", _r(rho))
    given = {"nodes_per_diameter": f.ds.attrs["nodes_per_diameter"], "rho_m": rho}
    if "contact_gap" in f.ds.attrs:
        given["contact_gap"] = f.number("contact_gap")
    _construct(f, LatticeParams, given)


def _packing_consistency(f: _File) -> None:
    dim = _dimension(f, "z")
    sides = ("width", "height", "depth")[:dim]
    box = [f.number(side, positive=True) for side in sides]
    for name, side in zip("xyz", box, strict=False):
        v = f.values(name)
        # [0, side] closed: folding a position into [0, side) can round up to side.
        f.mismatch(f"variable {name!r} (a centre inside the periodic box [0, {side:g}])",
                   f"in [0, {side:g}]", (v < 0) | (v > side), v)  # fmt: skip
    n = f.size("particle")
    if f.number("n_particles", integer=True) != n:
        f.fail("attribute 'n_particles'", f"the particle count {n}", f.ds.attrs["n_particles"])
    phi = float(np.sum(ball_volume(f.values("radius"), dim)) / math.prod(box))
    if not math.isclose(f.number("solid_fraction"), phi, rel_tol=1e-9):
        f.fail("attribute 'solid_fraction'", f"the particles' {('area', 'volume')[dim - 2]} "
               f"over the box's {phi:.9g}", _r(f.ds.attrs["solid_fraction"]))  # fmt: skip
    if "rattler" in f.ds and f.number("n_rattlers", integer=True) != int(f.values("rattler").sum()):
        f.fail("attribute 'n_rattlers'", f"the rattler count {int(f.values('rattler').sum())}",
               f.ds.attrs["n_rattlers"])  # fmt: skip
    _params(f, PackingParams)


def _dimension(f: _File, third: str) -> int:
    """The file's ``dimension`` attribute (2 where absent); 3 needs the variable ``third``."""
    dim = f.number("dimension", integer=True) if "dimension" in f.ds.attrs else 2
    if dim not in (2, 3):
        f.fail("attribute 'dimension'", "2 or 3", f.ds.attrs["dimension"])
    if (third in f.ds) != (dim == 3):
        f.fail(f"variable {third!r}", f"present exactly when dimension is 3 (dimension {dim})",
               "present" if third in f.ds else "absent")  # fmt: skip
    return dim


def _pairs(f: _File) -> None:
    p, q = f.values("contact_p"), f.values("contact_q")
    f.mismatch("variable 'contact_q' (contact_p < contact_q)", p + 1, q <= p, q)


def _axial_vars(f: _File, dim: int, *names: str) -> str:
    """The loading axis of a ``dim``-D file, whose variables ``names`` must be present.

    ``names`` hold ``{a}`` for the axis; their other-axis twins must be absent.
    """
    a, other = axial(dim), axial(5 - dim)
    for name in names:
        if name.format(a=a) not in f.ds:
            f.missing(f"variable {name.format(a=a)!r} (the axial {a} of a {dim}D file)")
        if name.format(a=other) in f.ds:
            f.fail(f"variable {name.format(a=other)!r}", f"absent: the loading axis of a {dim}D "
                   f"file is {a}", "present")  # fmt: skip
    return a


def _run_consistency(f: _File) -> None:
    _params(f, SolveParams, none="default")
    a = _axial_vars(f, _dimension(f, "u_z"), "macro_stress_{a}", "macro_strain_{a}")
    strain = float(f.values(f"macro_strain_{a}"))
    sign = 1.0 if f.ds.attrs["loading"] == "tension" else -1.0
    expected = sign * float(f.ds.attrs["strain"])
    if not math.isclose(strain, expected, rel_tol=1e-12):
        f.fail(f"variable 'macro_strain_{a}'", f"{expected:g} (the attribute 'strain', signed "
               f"by the loading {f.ds.attrs['loading']!r})", _r(strain))  # fmt: skip
    modulus = float(f.values(f"macro_stress_{a}")) / strain
    if not math.isclose(float(f.values("effective_modulus")), modulus, rel_tol=1e-9):
        f.fail("variable 'effective_modulus'", f"macro_stress_{a} / macro_strain_{a} = "
               f"{modulus:.9g}", _r(float(f.values("effective_modulus"))))  # fmt: skip
    phase, node_class = f.values("node_phase"), f.values("node_class")
    expected = np.where(phase == 0, 0, np.where(phase == 2, 3, 1))
    bad = np.where(phase == 1, ~np.isin(node_class, (1, 2)), node_class != expected)
    f.mismatch(
        "variable 'node_class' (0 on void, 1 or 2 on particle, 3 on matrix nodes)",
        lambda k: "1 or 2" if phase[k] == 1 else expected[k],
        bad,
        node_class,
    )
    _pairs(f)


def _fracture_consistency(f: _File) -> None:
    _params(f, SolveParams, none="default")
    fparams = _params(f, FractureParams)
    if "crack_opening_used" in f.ds.attrs:  # the crack opening the saw-tooth law ran with
        used = fparams.crack_opening_at(f.number("spacing", positive=True))
        got = f.number("crack_opening_used")
        if abs(got - used) > 1e-12 * abs(used):
            f.fail("attribute 'crack_opening_used'", f"{used!r} (the crack opening, or "
                   "crack_strain times the spacing, with teeth > 1; else 0)", _r(got))  # fmt: skip
    status = f.ds.attrs.get("status")
    if status not in FRACTURE_STATUS:
        f.fail("attribute 'status'", " or ".join(FRACTURE_STATUS), _r(status))
    n_event = f.size("event")
    if "n_events" in f.ds.attrs and f.number("n_events", integer=True) != n_event:
        f.fail("attribute 'n_events'", f"the event count {n_event}", f.ds.attrs["n_events"])
    event_bond = f.values("event_bond")
    cls = f.rebuilt_classes[event_bond]
    f.mismatch("variable 'event_class' (the class of the bond event_bond)", cls,
               f.values("event_class") != cls, f.values("event_class"))  # fmt: skip
    # The saw-tooth law (attribute teeth): an event steps a bond down a tooth; its last one,
    # event_tooth = teeth, breaks it. Files without event_tooth log breaks only.
    teeth = f.number("teeth", integer=True) if "teeth" in f.ds.attrs else 1
    final = np.ones(n_event, dtype=bool)
    if "event_tooth" in f.ds:
        tooth = f.values("event_tooth")
        f.mismatch(f"variable 'event_tooth' (at most the attribute teeth = {teeth})", str(teeth),
                   tooth > teeth, tooth)  # fmt: skip
        final = tooth == teeth
        if "bond_tooth" in f.ds:
            reached = np.zeros(f.size("bond"), dtype=np.int64)
            np.maximum.at(reached, event_bond, tooth)
            got = f.values("bond_tooth")
            f.mismatch("variable 'bond_tooth' (the last event_tooth of each bond, 0 without "
                       "events)", reached, got != reached, got)  # fmt: skip
    broken = np.zeros(f.size("bond"), dtype=bool)
    broken[event_bond[final]] = True
    got = f.values("bond_broken")
    f.mismatch("variable 'bond_broken' (1 exactly on the bonds that the event log breaks "
               "for good)", broken.astype(int), got != broken, got)  # fmt: skip


def _dem_consistency(f: _File) -> None:
    _params(f, DemParams, none="none")
    _pairs(f)


def _grid_labels(f: _File, dims: tuple[str, ...]) -> None:
    for dim in dims:
        if dim not in f.ds.coords:
            f.missing(f"coordinate {dim!r} (a grid dimension)")
    loading = f.values("loading")
    bad = ~np.isin(loading, LOADINGS)
    if bad.any():
        f.fail("coordinate 'loading'", " or ".join(LOADINGS), _r(loading[bad][0]), _first(bad))
    for name in f.ds.coords:
        if str(name).startswith("bin_"):
            centres = f.values(name)
            steps = np.diff(centres)
            if steps.size and not (steps > 0).all():
                f.fail(
                    f"coordinate {name!r}",
                    "increasing bin centres",
                    _show(centres[int(np.argmax(steps <= 0)) + 1]),
                    int(np.argmax(steps <= 0)) + 1,
                )


def _study_consistency(f: _File) -> None:
    _grid_labels(f, _STUDY_GRID)
    _axial_vars(f, _dimension(f, "pdf_sigma_zz"), "pdf_sigma_{a}", "moment_sigma_{a}")
    kp = f.values("kp_over_km")
    f.mismatch("coordinate 'kp_over_km' (k_p / k_m > 0)", "> 0", ~(kp > 0), kp)


def _fracture_study_consistency(f: _File) -> None:
    _grid_labels(f, _FRACTURE_GRID)


def _convergence_consistency(f: _File) -> None:
    for dim in _LADDER:
        if dim not in f.ds.coords:
            f.missing(f"coordinate {dim!r} (the resolution ladder)")
    nd = f.values("nodes_per_diameter")
    steps = np.diff(nd)
    if nd.size < 2 or not (steps > 0).all() or not (nd >= 2).all():
        f.fail("coordinate 'nodes_per_diameter'", "at least 2 increasing values >= 2",
               _show(nd))  # fmt: skip
    gap = f.values("contact_gap")
    f.mismatch("coordinate 'contact_gap' (>= 0)", ">= 0", ~(gap >= 0), gap)


def _grains_consistency(f: _File) -> None:
    dim = _dimension(f, "grain_z")
    pixel = f.number("pixel_size_d_mean", positive=True)
    label = f.values("label")
    n = f.size("grain")
    if f.number("n_grains", integer=True) != n:
        f.fail("attribute 'n_grains'", f"the grain count {n}", f.ds.attrs["n_grains"])
    # (rows, cols) or (planes, rows, cols): the sides along x, y (3D: depth) and z.
    sides = (("width", -1), ("height", -2)) if dim == 2 else (("width", -1), ("depth", -2),
                                                               ("height", -3))  # fmt: skip
    for name, axis in sides:
        side = label.shape[axis]
        if not math.isclose(f.number(name, positive=True), side * pixel, rel_tol=1e-9):
            f.fail(f"attribute {name!r}", f"{side} pixels of {pixel:.9g} = {side * pixel:.9g}",
                   _r(f.ds.attrs[name]))  # fmt: skip
    f.mismatch(f"variable 'label' (0 for pore or a grain 1..{n}; flat index in C order)",
               f"at most {n}", label.ravel() > n, label.ravel())  # fmt: skip
    area = np.bincount(label.ravel(), minlength=n + 1)[1:] * pixel**dim
    got = f.values("grain_area")
    f.mismatch(f"variable 'grain_area' (the grain's {('pixels', 'voxels')[dim - 2]} times "
               f"the {('pixel area', 'voxel volume')[dim - 2]})", area,
               ~np.isclose(got, area, rtol=1e-9, atol=0.0), got)  # fmt: skip
    if "grain_source_label" in f.ds:  # renumbered in the order of the input's labels
        source = f.values("grain_source_label")
        f.mismatch(
            "variable 'grain_source_label' (the input's labels, in increasing order)",
            "above the previous grain's",
            np.r_[False, np.diff(source) <= 0],
            source,
        )
    if "input" in f.ds.attrs:
        _params(f, SegmentParams)


def _comparison_consistency(f: _File) -> None:
    method = [str(m) for m in f.values("method")]
    if method != ["lattice", "dem"]:
        f.fail("coordinate 'method'", "['lattice', 'dem']", method)
    if f.ds.attrs.get("loading") not in LOADINGS:
        f.fail("attribute 'loading'", " or ".join(LOADINGS), _r(f.ds.attrs.get("loading")))
    if f.number("n_shared_pairs", integer=True) < 1:
        f.fail("attribute 'n_shared_pairs'", "at least 1", f.ds.attrs["n_shared_pairs"])


_LATTICE_RULES = (
    Rule("lattice rows", _lattice_rows),
    Rule("node positions", _lattice_positions),
    Rule("bonds", _lattice_bonds),
    Rule("classes", _lattice_classes),
    Rule("counts", _lattice_counts),
)
#: The same for the files that hold no geometry (run and fracture files, lemsim.run): their
#: bonds are the lattice's, rebuilt from the phases and rows.
_RUN_LATTICE_RULES = (
    Rule("lattice rows", _lattice_rows),
    Rule("bonds", _run_bonds),
    Rule("classes", _particle_ids),
    Rule("counts", _run_counts),
)


@dataclass(frozen=True)
class Kind:
    """The contract of one kind of file: its variables and attributes, then its rules."""

    variables: dict[str, Var]
    attrs: tuple[str, ...]
    rules: tuple[Rule, ...]


KINDS: dict[str, Kind] = {
    "packing": Kind(PACKING_VARS, ("width", "height", "solid_fraction", "coordination",
                    "n_rattlers", "max_overlap", "seed"),
                    (Rule("packing", _packing_consistency),)),
    "grains": Kind(GRAINS_VARS, ("pixel_size", "unit", "pixel_size_d_mean", "width", "height",
                   "n_grains"), (Rule("grains", _grains_consistency),)),
    "lattice": Kind(LATTICE_VARS,
                    LATTICE_ATTRS, (*_LATTICE_RULES, Rule("parameters", _lattice_params))),
    "run": Kind({**{k: LATTICE_VARS[k] for k in RUN_LATTICE_VARS}, **RUN_VARS},
                (*LATTICE_ATTRS, "loading", "kp_over_km", "contact_law"),
                (*_RUN_LATTICE_RULES, Rule("run", _run_consistency))),
    "fracture": Kind({**{k: LATTICE_VARS[k] for k in RUN_LATTICE_VARS}, **FRACTURE_VARS},
                     (*LATTICE_ATTRS, "loading", "kp_over_km", "tension_pm", "status"),
                     (*_RUN_LATTICE_RULES, Rule("fracture", _fracture_consistency))),
    "dem": Kind(DEM_VARS, ("loading", "k_n", "method"), (Rule("dem", _dem_consistency),)),
    "summary": Kind(SUMMARY_VARS, (), (Rule("study", _study_consistency),)),
    "study": Kind(STUDY_VARS, (), (Rule("study", _study_consistency),)),
    "comparison": Kind(COMPARISON_VARS, ("loading", "n_shared_pairs"),
                       (Rule("comparison", _comparison_consistency),)),
    "fracture_study": Kind(FRACTURE_STUDY_VARS, (),
                           (Rule("fracture study", _fracture_study_consistency),)),
    "convergence": Kind(CONVERGENCE_VARS, (), (Rule("ladder", _convergence_consistency),)),
}  # fmt: skip


def validate(ds: xr.Dataset, kind: str, path: str | Path) -> None:
    """Check ``ds``, read from ``path``, against the contract of ``kind`` (module docstring).

    Raises
    ------
    InputFileError
        At the first breach, naming the file, the variable or attribute, what was expected
        and, for arrays, the first offending index.
    """
    spec = KINDS[kind]
    f = _File(ds, path, kind)
    for name in spec.attrs:
        f.attr(name)
    # The dims a 3D file declares; a bad dimension attribute is its kind's rule to report.
    dim = 3 if str(ds.attrs.get("dimension", 2)) == "3" else 2
    for name, var in spec.variables.items():
        _check_var(f, name, var.in_dimension(dim))
    for rule in spec.rules:
        rule.check(f)
