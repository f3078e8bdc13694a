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
      n_particles: 500
      seeds: [1, 2]
    dem:
      n_particles: 5000
      seeds: [1]
lattice:
  fracture:
    nodes_per_diameter: 10
    rho_m: [0.05, 0.12, max]
  stress:
    nodes_per_diameter: 20
    rho_m: [0.02, 0.06, 0.12, max]
  dem:
    nodes_per_diameter: 10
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
study:
  sigma_yy_bins: {lo: -2.0, hi: 8.0, count: 100}
