# The paper's full grid (Topin, Radjai & Delenne, PRE 79, 051302, 2009).
packing:
  diameter_ratio: 2.0
  pressure: 5.0e-5
  contact_stiffness: 1.0
  friction: 0.0
  samples:
    stress:
      n_particles: 500
      seeds: [1, 2, 3, 4, 5]
    fracture:
      n_particles: 100
      seeds: [1, 2]
    dem:
      n_particles: 5000
      seeds: [1]
# Resolutions and model from the convergence study (docs/reproduction.md, "Resolution
# convergence"): contact zones of 1/20 diameter; 28 nodes per diameter for the stress grid,
# 20 for the DEM comparison and for the fracture grid (with the saw-tooth bond law).
lattice:
  contact_gap: 0.05
  fracture:
    nodes_per_diameter: 20
    rho_m: [0.05, 0.12, max]
  stress:
    nodes_per_diameter: 28
    rho_m: [0.02, 0.06, 0.12, max]
  dem:
    nodes_per_diameter: 20
    rho_m: [0.05]
solve:
  loadings: [tension, compression]
  strain: 1.0e-3
  contact_law: unilateral
  platens: frictionless
  solver: auto
  stress:
    kp_over_km: [1, 5, 25]
  dem:
    kp_over_km: [25]
dem:
  k_n: 1.0
  friction: 0.4
  method: md
  force_tolerance: 1.0e-6
  increments: 1
fracture:
  loadings: [tension, compression]
  kp_over_km: 25
  tension_pm: [2.5e-4, 5.0e-4, 1.0e-3]
  stop_fraction: 0.3
  # The local criterion with the saw-tooth bond law in tension (docs/model.md, "Objective
  # fracture"): 5 teeth down a softening line that ends at a crack opening of crack_strain
  # lattice spacings (3e-4 mean diameters at 20 nodes per diameter), the same ductility for
  # every bond at every spacing: "The ductility ladder" shows the compressive strength set
  # by that ratio alone. The teeth lie at geometrically spaced elongations ("Where the
  # teeth lie": 5 uniform teeth put the tensile strength 29 % under the many-teeth limit,
  # 5 geometric ones 8 %, at two to three times the cost).
  critical_distance: 0.0
  teeth: 5
  crack_strain: 6.0e-3
  tooth_spacing: geometric
study:
  sigma_yy_bins: {lo: -2.0, hi: 8.0, count: 100}
# The resolution-convergence study (snakemake convergence; docs/reproduction.md,
# "Resolution convergence"): contact_gap 0 is the paper's model; 0.05 makes grains closer
# than 1/20 of a mean diameter meet in contact zones (docs/model.md, "Contact zones").
convergence:
  contact_gap: [0.0, 0.05]
  loadings: [tension, compression]
  stress:
    n_particles: 200
    seeds: [1, 2, 3]
    nodes_per_diameter: [10, 14, 20, 28, 40]
    rho_m: [0.05, 0.12, max]
    kp_over_km: [1, 25]
  fracture:
    n_particles: 100
    seeds: [1, 2, 3]
    nodes_per_diameter: [10, 14, 20, 28]
    rho_m: [0.12]
    kp_over_km: 25
    tension_pm: [5.0e-4]
    laws:  # the brittle law, local and at a critical distance; the saw-tooth, local
      - {critical_distance: 0.0, teeth: 1}
      - {critical_distance: 0.2, teeth: 1}
      - {critical_distance: 0.0, teeth: 5}
    loadings: [tension, compression]
  dem:
    n_particles: 5000
    seeds: [1]
    nodes_per_diameter: [10, 14, 20, 28]
    rho_m: [0.05]
    kp_over_km: [25]
    loadings: [compression]
