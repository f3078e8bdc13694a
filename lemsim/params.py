"""Frozen, validated parameter sets of each pipeline step.

Every dataclass checks its values at construction and raises :class:`ValueError` naming the
parameter and what was expected. The field names are the config keys of
``workflow/schemas/config.schema.yaml`` and the CLI long options (with ``-`` for ``_``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

#: Neighbour-list skin of the packing DEM, in mean diameters.
PACKING_SKIN = 0.25
#: Densest solid fraction assumed when checking that the periodic box stays large enough.
PHI_CHECK = 0.9


def _require(ok: bool, name: str, expected: str, value: object) -> None:
    if not ok:
        raise ValueError(f"{name}: expected {expected}, got {value!r}")


def _require_choices(params: object) -> None:
    for name, allowed in params.CHOICES.items():
        value = getattr(params, name)
        _require(value in allowed, name, " or ".join(allowed), value)


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def ball_volume(radius: np.ndarray, dimension: int) -> np.ndarray:
    """Area (``dimension`` 2) or volume (3) of disks or spheres of radii ``radius``."""
    return np.pi * radius**2 if dimension == 2 else 4.0 / 3.0 * np.pi * radius**3


@dataclass(frozen=True)
class PackingParams:
    """Parameters of a jammed packing made by discrete-element isotropic compression.

    Lengths are in mean particle diameters; forces and the pressure in units where the
    contact stiffness ``contact_stiffness`` (a 2D spring constant, force per length) is
    given explicitly, so ``pressure / contact_stiffness`` sets the typical overlap.

    Parameters
    ----------
    n_particles
        Number of disks N; at least :meth:`min_particles` (12 for the default ratio), so
        that the periodic box is wider than twice the interaction range.
    seed
        Seed of ``numpy.random.default_rng`` for the diameters and the initial positions.
    diameter_ratio
        d_max / d_min of the uniform diameter distribution (mean diameter 1); 1 gives a
        monodisperse packing.
    pressure
        Target confining pressure (force per length, 2D), > 0. Mean overlap is about
        ``pressure / contact_stiffness``: 5e-5 gives about 5e-5 of the mean diameter.
    contact_stiffness
        Normal contact stiffness k_n, > 0. The tangential stiffness equals it.
    friction
        Coulomb friction coefficient between disks during compression, >= 0.
    force_tolerance
        Static equilibrium: largest residual force on any particle over the mean contact
        force.
    pressure_tolerance
        Relative tolerance on the final pressure.
    initial_solid_fraction
        Solid fraction of the random dilute initial state, in (0, 0.8).
    max_steps
        Cap on the number of FIRE steps; exceeding it raises with the residual.
    dimension
        2 (disks in a periodic square) or 3 (spheres in a periodic cube, frictionless:
        ``friction`` must be 0). In 3D the pressure is a force per area and
        ``contact_stiffness`` a force per length.
    """

    n_particles: int = 500
    seed: int = 1
    diameter_ratio: float = 2.0
    pressure: float = 5e-5
    contact_stiffness: float = 1.0
    friction: float = 0.0
    force_tolerance: float = 1e-7
    pressure_tolerance: float = 1e-3
    initial_solid_fraction: float = 0.4
    max_steps: int = 2_000_000
    dimension: int = 2

    def __post_init__(self) -> None:
        _require(self.dimension in (2, 3) and not isinstance(self.dimension, bool),
                 "dimension", "2 (disks) or 3 (spheres)", self.dimension)  # fmt: skip
        for name in ("n_particles", "seed", "max_steps"):
            value = getattr(self, name)
            _require(
                isinstance(value, int) and not isinstance(value, bool),
                name,
                "an integer",
                value,
            )
        _require(self.n_particles >= 2, "n_particles", "an integer >= 2", self.n_particles)
        _require(self.seed >= 0, "seed", "an integer >= 0", self.seed)
        _require(self.max_steps >= 1, "max_steps", "an integer >= 1", self.max_steps)
        _require(
            _is_real(self.diameter_ratio) and self.diameter_ratio >= 1.0,
            "diameter_ratio",
            "a number >= 1",
            self.diameter_ratio,
        )
        n_min = self.min_particles()
        _require(
            self.n_particles >= n_min,
            "n_particles",
            f"an integer >= {n_min} for diameter_ratio {self.diameter_ratio} (the periodic "
            "box must exceed twice the interaction range)",
            self.n_particles,
        )
        for name in (
            "diameter_ratio",
            "pressure",
            "contact_stiffness",
            "friction",
            "force_tolerance",
            "pressure_tolerance",
            "initial_solid_fraction",
        ):
            _require(_is_real(getattr(self, name)), name, "a finite number", getattr(self, name))
        _require(self.pressure > 0.0, "pressure", "a number > 0", self.pressure)
        _require(
            self.contact_stiffness > 0.0,
            "contact_stiffness",
            "a number > 0",
            self.contact_stiffness,
        )
        _require(self.friction >= 0.0, "friction", "a number >= 0", self.friction)
        _require(self.dimension == 2 or self.friction == 0.0, "friction",
                 "0 for spheres (dimension 3 packs frictionless)", self.friction)  # fmt: skip
        _require(
            self.force_tolerance > 0.0, "force_tolerance", "a number > 0", self.force_tolerance
        )
        _require(
            self.pressure_tolerance > 0.0,
            "pressure_tolerance",
            "a number > 0",
            self.pressure_tolerance,
        )
        _require(
            0.0 < self.initial_solid_fraction < 0.8,
            "initial_solid_fraction",
            "a number in (0, 0.8)",
            self.initial_solid_fraction,
        )

    def min_particles(self) -> int:
        """Fewest particles for which the minimum image is unique.

        At solid fraction 0.9 the periodic box must be wider than twice the interaction
        range ``d_max + PACKING_SKIN``.
        """
        need = 2.0 * (self.d_max + PACKING_SKIN)
        return max(2, math.ceil(need**self.dimension * PHI_CHECK / self.mean_volume()))

    def mean_volume(self) -> float:
        """Mean area of a disk (2D) or volume of a sphere (3D), ``E[d^D]`` exactly."""
        a, b, dim = self.d_min, self.d_max, self.dimension
        if dim == 2:
            return math.pi / 4.0 * (1.0 + (b - a) ** 2 / 12.0)
        moment = a**3 if b == a else (b**4 - a**4) / (4.0 * (b - a))
        return math.pi / 6.0 * moment

    @property
    def d_min(self) -> float:
        """Smallest diameter, ``2 / (1 + ratio)`` so that the mean diameter is 1."""
        return 2.0 / (1.0 + self.diameter_ratio)

    @property
    def d_max(self) -> float:
        """Largest diameter, ``2 ratio / (1 + ratio)``."""
        return 2.0 * self.diameter_ratio / (1.0 + self.diameter_ratio)

    def as_attrs(self) -> dict[str, int | float]:
        """The parameters as netCDF global attributes."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class LatticeParams:
    """Parameters of the discretization of a sample on a lattice (triangular, or FCC in 3D).

    Parameters
    ----------
    nodes_per_diameter
        Lattice nodes per mean particle diameter n_d (spacing a = 1 / n_d), >= 2.
    rho_m
        Matrix area over the whole sample area, >= 0 and at most the pore fraction, or
        ``"max"`` to fill every pore.
    width
        Width W of the sample rectangle [0, W] x [0, H] cut from the periodic packing,
        in mean diameters, at most the box; None for the whole box.
    height
        Height H of the sample rectangle (along the loading axis: y in 2D, z in 3D); None
        for the whole box.
    depth
        Depth D of a 3D sample box [0, W] x [0, D] x [0, H] (along y); None for the whole
        box. Not used in 2D.
    contact_gap
        Contact zones, in mean diameters, >= 0: a pore node whose gap between its two
        nearest particle surfaces (``d1 + d2``) is below this joins its nearest particle,
        so that two grains closer than it meet in a contact zone of a width set by the gap
        (``pp`` bonds there: compression only under the unilateral contact law), and the
        matrix fills only the gaps from it up (``rho_m`` stays exact). 0 is the paper's
        model, whose tension modulus grows without limit as the lattice is refined
        (docs/model.md, "Contact zones").
    """

    nodes_per_diameter: int = 20
    rho_m: float | str = 0.01
    width: float | None = None
    height: float | None = None
    contact_gap: float = 0.0
    depth: float | None = None

    def __post_init__(self) -> None:
        _require(
            isinstance(self.nodes_per_diameter, int)
            and not isinstance(self.nodes_per_diameter, bool)
            and self.nodes_per_diameter >= 2,
            "nodes_per_diameter",
            "an integer >= 2",
            self.nodes_per_diameter,
        )
        _require(
            self.rho_m == "max" or (_is_real(self.rho_m) and self.rho_m >= 0.0),
            "rho_m",
            "a number >= 0 or 'max'",
            self.rho_m,
        )
        for name in ("width", "height", "depth"):
            value = getattr(self, name)
            _require(
                value is None or (_is_real(value) and value > 0.0),
                name,
                "a positive number or None (the whole box)",
                value,
            )
        _require(
            _is_real(self.contact_gap) and 0.0 <= self.contact_gap < 1.0,
            "contact_gap",
            "a number >= 0 and < 1 (mean diameters)",
            self.contact_gap,
        )


@dataclass(frozen=True)
class SegmentParams:
    """Parameters of a grain map made from an image (:mod:`lemsim.segment`).

    Parameters
    ----------
    pixel_size
        Side of one pixel, > 0, in ``unit``; required (no default).
    unit
        Unit of ``pixel_size``: ``"d_mean"`` (the pixel size is already in mean grain
        diameters, which then is not measured), or a physical length name (``"mm"``,
        ``"um"``, ...), in which case the mean diameter is measured on the grains.
    input
        ``"photo"`` (a grayscale or colour photograph, segmented), ``"mask"`` (a
        two-valued grain/pore image, grain = the higher value, split into grains) or
        ``"labels"`` (an integer label image, 0 = pore: its grains renumbered 1..N in the
        order of their labels, each keeping its own label as ``grain_source_label``, and
        merged or dropped under ``min_grain_area`` like the other routes' grains).
    smoothing
        Standard deviation of the Gaussian smoothing before the threshold, pixels, >= 0
        (photo).
    threshold
        ``"otsu"`` or a number in (0, 1): the fraction of the smoothed intensity range
        above its minimum (photo).
    grains
        ``"bright"`` (grains lighter than the pores) or ``"dark"`` (photo).
    min_distance
        Smallest distance between two grain centres (maxima of the distance transform),
        pixels, >= 1 (photo and mask).
    min_grain_area
        Grains of fewer pixels merge into the neighbour they share the longest border with,
        or become pore; holes in grains smaller than this are filled (photo), >= 1 (1:
        every grain kept).
    """

    pixel_size: float | None = None
    unit: str = "d_mean"
    input: str = "photo"
    smoothing: float = 1.0
    threshold: float | str = "otsu"
    grains: str = "bright"
    min_distance: int = 6
    min_grain_area: int = 20

    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "input": ("photo", "mask", "labels"),
        "grains": ("bright", "dark"),
    }

    def __post_init__(self) -> None:
        _require_choices(self)
        _require(
            _is_real(self.pixel_size) and self.pixel_size > 0.0,
            "pixel_size",
            "a number > 0 (the side of a pixel, in unit)",
            self.pixel_size,
        )
        _require(isinstance(self.unit, str) and self.unit.strip() != "", "unit",
                 "a length unit name or 'd_mean'", self.unit)  # fmt: skip
        _require(_is_real(self.smoothing) and self.smoothing >= 0.0, "smoothing",
                 "a number >= 0 (pixels)", self.smoothing)  # fmt: skip
        _require(
            self.threshold == "otsu" or (_is_real(self.threshold) and 0.0 < self.threshold < 1.0),
            "threshold",
            "'otsu' or a number in (0, 1)",
            self.threshold,
        )
        for name in ("min_distance", "min_grain_area"):
            value = getattr(self, name)
            _require(isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                     name, "an integer >= 1 (pixels)", value)  # fmt: skip

    def as_attrs(self) -> dict[str, int | float | str]:
        """The parameters as netCDF global attributes."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class ScanParams:
    """Parameters of a synthetic scan of a packing (:mod:`lemsim.scan`, ``lemsim voxelize``).

    Parameters
    ----------
    voxels_per_diameter
        Voxels (2D: pixels) per mean diameter, an integer >= 4.
    grow
        The particles' radii are multiplied by it, >= 1 and <= 1.5, before they are
        rendered; where two grown particles overlap, each voxel goes to the nearer centre,
        so that grown spheres become faceted grains pressed together along flat faces
        (1: the packing's own spheres, touching at points).
    output
        ``"labels"`` (an integer label volume, 0 = pore, grains 1..N) or ``"scan"`` (8-bit
        gray levels, pore 64 and grain 192 before blur and noise, as a CT scan would give).
    blur
        Standard deviation of the Gaussian point spread, voxels, >= 0 (scan): the partial
        volume at the grains' surfaces.
    noise
        Standard deviation of the Gaussian noise, in units of the grain-pore contrast
        (128 gray levels), >= 0 (scan).
    seed
        Seed of the noise, an integer >= 0 (scan).
    """

    voxels_per_diameter: int = 16
    grow: float = 1.0
    output: str = "labels"
    blur: float = 1.0
    noise: float = 0.1
    seed: int = 0

    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"output": ("labels", "scan")}

    def __post_init__(self) -> None:
        _require_choices(self)
        _require(isinstance(self.voxels_per_diameter, int)
                 and not isinstance(self.voxels_per_diameter, bool)
                 and self.voxels_per_diameter >= 4, "voxels_per_diameter",
                 "an integer >= 4", self.voxels_per_diameter)  # fmt: skip
        _require(_is_real(self.grow) and 1.0 <= self.grow <= 1.5, "grow",
                 "a number in [1, 1.5]", self.grow)  # fmt: skip
        for name in ("blur", "noise"):
            value = getattr(self, name)
            _require(_is_real(value) and value >= 0.0, name, "a number >= 0", value)
        _require(isinstance(self.seed, int) and not isinstance(self.seed, bool)
                 and self.seed >= 0, "seed", "an integer >= 0", self.seed)  # fmt: skip

    def as_attrs(self) -> dict[str, int | float | str]:
        """The parameters as attributes (the scan's provenance)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class SolveParams:
    """Parameters of one elastic solve of a lattice (docs/model.md §2–§4).

    Stiffnesses are 2D bond spring constants in units of the matrix bond stiffness.

    Parameters
    ----------
    loading
        ``"tension"`` or ``"compression"`` (uniaxial along y, displacement controlled).
    kp_over_km
        Particle bond stiffness k_p over the matrix bond stiffness k_m, > 0.
    k_m
        Matrix bond stiffness, > 0 (the unit).
    k_pm
        Interface (particle-matrix) bond stiffness; None for the harmonic mean
        2 k_p k_m / (k_p + k_m) (two half-bonds in series).
    k_pp
        Contact (particle-particle) bond stiffness; None for k_p.
    contact_law
        ``"unilateral"`` (contact bonds carry compression only) or ``"bilateral"``.
    platens
        ``"frictionless"`` (u_x free on both platen rows but one bottom node) or
        ``"clamped"`` (u_x = 0 on both).
    strain
        Magnitude of the imposed strain, > 0: the top platen moves by ``strain * L``
        (up in tension, down in compression), L the distance between the platen rows.
    solver
        ``"auto"`` or ``"direct"`` (the fastest exact backend installed: PARDISO, else
        CHOLMOD, else SuperLU), ``"amg"`` (by name only), or a backend by name,
        ``"pardiso"``, ``"cholmod"`` or ``"superlu"`` (see :mod:`lemsim.linear`).
    tolerance
        Equilibrium: out-of-balance force on the free dofs over the norm of the platen
        reactions (the round-off floor is about 1e-11 to 1e-10).
    regularization
        Proximal stiffness per free dof, relative to the smallest bond stiffness, added to
        every Newton matrix (docs/model.md §4: at most 1e-9): it pins floppy modes and, centred
        on the current iterate, biases no converged solution (the tests change it by 10x).
    max_active_set_iterations
        Cap on the contact active-set iterations; exceeding it raises.
    line_search
        ``"armijo"`` (the default): each Newton step is damped by an Armijo line search on
        the energy, which makes the contact iteration converge from any start.
        ``"none"``: full steps, the plain primal-dual active-set method (no energy
        evaluations); on sparsely cemented samples it can cycle between contact states,
        which raises.
    max_cg_iterations
        Cap on the CG iterations of one linear solve; exceeding it raises.
    reuse_iterations
        A contact state that differs from the factorized one by fewer contacts is solved by
        CG preconditioned with that factorization, in at most this many iterations, before
        the matrix is factorized anew (a numeric refactorization costs 2-4 solves).
    """

    loading: str = "compression"
    kp_over_km: float = 25.0
    k_m: float = 1.0
    k_pm: float | None = None
    k_pp: float | None = None
    contact_law: str = "unilateral"
    platens: str = "frictionless"
    strain: float = 1e-3
    solver: str = "auto"
    tolerance: float = 1e-9
    regularization: float = 1e-9
    max_active_set_iterations: int = 100
    line_search: str = "armijo"
    max_cg_iterations: int = 2000
    reuse_iterations: int = 4

    #: The allowed values of the string fields (the CLI's choices too).
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "loading": ("tension", "compression"),
        "contact_law": ("unilateral", "bilateral"),
        "platens": ("frictionless", "clamped"),
        "solver": ("auto", "direct", "amg", "pardiso", "cholmod", "superlu"),
        "line_search": ("armijo", "none"),
    }

    def __post_init__(self) -> None:
        _require_choices(self)
        for name in ("kp_over_km", "k_m", "strain", "tolerance", "regularization"):
            value = getattr(self, name)
            _require(_is_real(value) and value > 0.0, name, "a number > 0", value)
        for name in ("k_pm", "k_pp"):
            value = getattr(self, name)
            _require(
                value is None or (_is_real(value) and value > 0.0),
                name,
                "a number > 0 or None (the default rule)",
                value,
            )
        for name in ("max_active_set_iterations", "max_cg_iterations", "reuse_iterations"):
            value = getattr(self, name)
            _require(
                isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                name,
                "an integer >= 1",
                value,
            )

    @property
    def k_p(self) -> float:
        """Particle bond stiffness."""
        return self.kp_over_km * self.k_m

    def class_stiffness(self) -> np.ndarray:
        """Bond stiffness per class, indexed by the lattice bond class (p, m, pm, pp)."""
        k_pm = 2 * self.k_p * self.k_m / (self.k_p + self.k_m) if self.k_pm is None else self.k_pm
        k_pp = self.k_p if self.k_pp is None else self.k_pp
        return np.array([self.k_p, self.k_m, k_pm, k_pp])

    def as_attrs(self) -> dict[str, int | float | str]:
        """The parameters as netCDF global attributes (None written as 'default')."""
        return {
            f.name: "default" if getattr(self, f.name) is None else getattr(self, f.name)
            for f in fields(self)
        }


@dataclass(frozen=True)
class DemParams:
    """Parameters of the cohesive discrete-element model (docs/model.md §7).

    Forces in units of k_n times a mean diameter.

    Parameters
    ----------
    loading
        ``"tension"`` or ``"compression"``.
    k_n
        Normal contact stiffness, > 0.
    k_t
        Tangential contact stiffness; None for k_n.
    friction
        Coulomb coefficient mu in ``|f_t| <= mu f_n + c_t``, >= 0.
    cohesion
        c_t, tangential cohesion of a bonded contact; None for no limit (nothing slides
        while bonded, the default: the comparison is then elastic like the lattice).
    tensile_strength
        Tension at which a bond breaks for good; None for unbreakable bonds.
    strain
        Magnitude of the imposed strain, > 0.
    platens
        ``"frictionless"`` or ``"clamped"`` (as for the lattice).
    method
        ``"md"`` (damped explicit dynamics, quasi-static increments) or ``"static"``
        (one sparse solve, valid while nothing slides or breaks).
    force_tolerance
        Equilibrium of the dynamics: largest net force (or torque over radius) on a free
        dof over the mean ``|f_n|``.
    max_steps
        Cap on the dynamics steps of one increment; exceeding it raises.
    increments
        Steps of the platen displacement, each relaxed to equilibrium.
    """

    loading: str = "compression"
    k_n: float = 1.0
    k_t: float | None = None
    friction: float = 0.4
    cohesion: float | None = None
    tensile_strength: float | None = None
    strain: float = 1e-3
    platens: str = "frictionless"
    method: str = "md"
    force_tolerance: float = 1e-6
    max_steps: int = 2_000_000
    increments: int = 1

    #: The allowed values of the string fields (the CLI's choices too).
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "loading": ("tension", "compression"),
        "platens": ("frictionless", "clamped"),
        "method": ("md", "static"),
    }

    def __post_init__(self) -> None:
        _require_choices(self)
        for name in ("k_n", "strain", "force_tolerance"):
            value = getattr(self, name)
            _require(_is_real(value) and value > 0.0, name, "a number > 0", value)
        _require(_is_real(self.friction) and self.friction >= 0.0, "friction",
                 "a number >= 0", self.friction)  # fmt: skip
        for name in ("k_t", "cohesion", "tensile_strength"):
            value = getattr(self, name)
            lower_ok = value is None or (_is_real(value) and value > 0.0)
            if name == "cohesion":
                lower_ok = value is None or (_is_real(value) and value >= 0.0)
            _require(lower_ok, name, "a positive number or None", value)
        for name in ("max_steps", "increments"):
            value = getattr(self, name)
            _require(isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                     name, "an integer >= 1", value)  # fmt: skip

    @property
    def k_t_value(self) -> float:
        """Tangential stiffness (k_n when not given)."""
        return self.k_n if self.k_t is None else self.k_t

    @property
    def cohesion_value(self) -> float:
        """c_t, infinite when not given."""
        return math.inf if self.cohesion is None else self.cohesion

    @property
    def strength_value(self) -> float:
        """Tensile strength, infinite when not given."""
        return math.inf if self.tensile_strength is None else self.tensile_strength

    def as_attrs(self) -> dict[str, int | float | str]:
        """The parameters as netCDF global attributes (None written as 'none')."""
        return {
            f.name: "none" if getattr(self, f.name) is None else getattr(self, f.name)
            for f in fields(self)
        }


#: Bond classes in the order of the lattice's class flags (p, m, pm, pp).
_CLASSES = ("p", "m", "pm", "pp")


@dataclass(frozen=True)
class FractureParams:
    """Thresholds and stopping rules of an event-driven fracture run (docs/model.md §3, §4).

    Thresholds are bond forces in units of ``k_m`` times the lattice spacing ``a``, so that
    they describe the same material at every resolution: a matrix bond with
    ``tension_m = 1e-3`` breaks at an elongation of ``1e-3 a``. A bond breaks for good when
    its tension exceeds ``tension_<class>`` or its compression exceeds
    ``compression_<class>``, unless ``teeth > 1``: then a bond that reaches its tensile
    threshold softens along a saw-tooth (below) and breaks for good at its last tooth.
    Contact bonds (``pp``) carry no tension under the unilateral contact law, so
    ``tension_pp`` only acts under ``contact_law: bilateral``.

    The defaults follow a concrete-like ordering: the matrix is weaker than the grains
    (5x), the interface weaker than the matrix (half), compression strengths ten times the
    tensile ones.

    Parameters
    ----------
    tension_p, tension_m, tension_pm, tension_pp
        Tensile thresholds of the particle, matrix, interface and contact bonds, > 0.
    compression_p, compression_m, compression_pm, compression_pp
        Compressive thresholds (magnitudes), > 0.
    stop_fraction
        The run stops once the stress of ``softening`` falls below this fraction of the
        peak stress, in [0, 1) (0: until the sample disconnects).
    max_events
        Cap on the number of broken bonds; reaching it ends the run with status
        ``max_events`` (not an error: the log so far is exact).
    refactor_period
        Number of low-rank modifications (broken bonds and contact changes) held against
        one factorization before the matrix is refactorized, >= 1; also the number of
        columns cached for bonds likely to change next (:mod:`lemsim.lowrank`). Memory:
        ``16 refactor_period`` bytes a dof.
    critical_distance
        Radius ``l`` of the disk over which a bond's force is averaged before it is
        compared with its threshold, in mean diameters, >= 0 (:mod:`lemsim.averaging`;
        the theory of critical distances). 0, or any ``l`` up to the lattice spacing, is
        the local criterion: each bond's own force.
    average_over
        Which bonds that average counts: ``"intact"`` (their forces) or ``"all"`` (broken
        bonds too, with the force they would carry intact at their elongation; the
        nonlocal damage model), :mod:`lemsim.averaging`.
    softening
        Which stress ``stop_fraction`` watches: ``"next_break"``, the stress at which the
        next bond breaks (a dip of the saw-tooth ends the run), or ``"held_strain"``, the
        stress the sample carries at the largest strain reached so far with the bonds
        left (displacement control: a local cascade that the sample survives does not end
        the run; runs are longer).
    teeth
        Teeth of the sequentially linear saw-tooth bond law in tension, >= 1. 1 is the
        elastic-brittle law (a bond breaks at its first threshold). With ``n > 1`` a bond
        that reaches its tensile threshold ``F_t`` is not removed: its tooth ``i`` (``1 ..
        n - 1``) has the threshold ``F_t (1 - i / n)`` and the secant stiffness that puts
        it on a straight softening line from ``(F_t / k, F_t)`` down to zero force (force
        against elongation); reaching the threshold of tooth ``n - 1`` breaks it for good.
        Compressive breaks stay brittle (:func:`lemsim.sawtooth.teeth_of`). Where on the
        line the teeth lie is ``tooth_spacing``.
    tooth_spacing
        Where the teeth's corners ``(delta_i, F_i)`` lie on the softening line, tooth ``i``
        of ``n`` (``x = i / n``; ``delta_t = F_t / k``, ``delta_e`` the line's end):
        ``"uniform"``, equally spaced, ``delta_i = delta_t + x (delta_e - delta_t)`` (the
        thresholds above); ``"geometric"``, in geometric progression,
        ``delta_i = delta_t (delta_e / delta_t)^x``, each threshold on the line. A step
        down at ``delta_i`` keeps ``F_{i+1} delta_i / delta_{i+1}`` of the force: under
        uniform teeth the first step of a ductile bond is nearly brittle (5 teeth at a
        ductility ``w_c / delta_t = 23``: it keeps 9 % of ``F_t``), under geometric ones
        every step keeps about the same share (45 % there). docs/model.md, "Where the teeth lie".
    crack_opening
        The crack opening ``w_c`` of the linear softening law that the teeth stand for, in
        mean diameters, the same for every class and at every resolution: each bond
        dissipates ``F_t w_c / 2`` down its teeth at fixed elongation (proportional to the
        spacing: a fracture energy per unit crack length), the teeth's line being stretched
        past ``w_c`` until it does (:func:`lemsim.sawtooth.equivalent_end`). Must exceed
        every softening bond's elastic limit ``F_t / k`` (checked against the lattice); 0
        (unused) when ``teeth = 1``, or when ``crack_strain`` gives ``w_c`` instead.
    crack_strain
        The crack opening as a multiple of the lattice spacing ``a`` (dimensionless: the
        elongation over the bond's length at which its softening line reaches zero force),
        ``w_c = crack_strain * a``: every bond then has the same ductility ``w_c / (F_t / k)``
        at every resolution, and dissipates ``F_t w_c / 2 ∝ a^2`` (a fracture energy per
        unit crack length that falls like ``a``; docs/model.md, "The ductility ladder").
        0 (unused) when ``teeth = 1`` or when ``crack_opening`` is given; with ``teeth > 1``
        exactly one of the two is > 0 (:meth:`crack_opening_at`).
    """

    tension_p: float = 5e-3
    tension_m: float = 1e-3
    tension_pm: float = 5e-4
    tension_pp: float = 5e-3
    compression_p: float = 5e-2
    compression_m: float = 1e-2
    compression_pm: float = 5e-3
    compression_pp: float = 5e-2
    stop_fraction: float = 0.1
    max_events: int = 100_000
    refactor_period: int = 128
    critical_distance: float = 0.0
    average_over: str = "intact"
    softening: str = "next_break"
    teeth: int = 1
    crack_opening: float = 0.0
    crack_strain: float = 0.0
    tooth_spacing: str = "uniform"

    #: The allowed values of the string fields (the CLI's choices too).
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "average_over": ("intact", "all"),
        "softening": ("next_break", "held_strain"),
        "tooth_spacing": ("uniform", "geometric"),
    }

    def __post_init__(self) -> None:
        for mode in ("tension", "compression"):
            for c in _CLASSES:
                name = f"{mode}_{c}"
                value = getattr(self, name)
                _require(_is_real(value) and value > 0.0, name, "a number > 0", value)
        _require(_is_real(self.stop_fraction) and 0.0 <= self.stop_fraction < 1.0,
                 "stop_fraction", "a number in [0, 1)", self.stop_fraction)  # fmt: skip
        for name in ("max_events", "refactor_period", "teeth"):
            value = getattr(self, name)
            _require(isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                     name, "an integer >= 1", value)  # fmt: skip
        _require(_is_real(self.critical_distance) and self.critical_distance >= 0.0,
                 "critical_distance", "a length >= 0 in mean diameters",
                 self.critical_distance)  # fmt: skip
        _require(_is_real(self.crack_opening) and self.crack_opening >= 0.0, "crack_opening",
                 "a length >= 0 in mean diameters", self.crack_opening)  # fmt: skip
        _require(_is_real(self.crack_strain) and self.crack_strain >= 0.0, "crack_strain",
                 "a number >= 0 (a multiple of the lattice spacing)",
                 self.crack_strain)  # fmt: skip
        _require(self.teeth == 1 or self.crack_opening > 0.0 or self.crack_strain > 0.0,
                 "crack_opening", f"a length > 0 in mean diameters with teeth = "
                 f"{self.teeth} (or crack_strain > 0)", self.crack_opening)  # fmt: skip
        _require(not (self.crack_opening > 0.0 and self.crack_strain > 0.0), "crack_strain",
                 f"0 when crack_opening is given ({self.crack_opening!r}): one of the two "
                 "sets the crack opening", self.crack_strain)  # fmt: skip
        _require_choices(self)

    def crack_opening_at(self, spacing: float) -> float:
        """The saw-tooth's crack opening ``w_c`` at the lattice spacing, in mean diameters.

        ``crack_opening`` when it is given, else ``crack_strain * spacing``; 0 for the
        elastic-brittle law (``teeth = 1``), which has no softening line.
        """
        if self.teeth == 1:
            return 0.0
        return self.crack_opening if self.crack_opening > 0.0 else self.crack_strain * spacing

    def thresholds(self) -> tuple[np.ndarray, np.ndarray]:
        """Tensile and compressive thresholds per class (p, m, pm, pp), in k_m a."""
        t = np.array([getattr(self, f"tension_{c}") for c in _CLASSES])
        c = np.array([getattr(self, f"compression_{c}") for c in _CLASSES])
        return t, c

    def as_attrs(self) -> dict[str, int | float]:
        """The parameters as netCDF global attributes."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
