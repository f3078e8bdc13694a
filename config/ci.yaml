# Reduced grid for CI: the same rules on small samples.
packing:
  diameter_ratio: 2.0
  pressure: 5.0e-5
  contact_stiffness: 1.0
  friction: 0.0
  samples:
    stress:
      n_particles: 200
      seeds: [1, 2]
    fracture:
      n_particles: 100
      seeds: [1]
    dem:
      n_particles: 500
      seeds: [1]
lattice:
  fracture:
    nodes_per_diameter: 8
    rho_m: [0.05, 0.12]
  stress:
    nodes_per_diameter: 10
    rho_m: [0.05, max]
  dem:
    nodes_per_diameter: 8
    rho_m: [0.05]
solve:
  loadings: [tension, compression]
  strain: 1.0e-3
  contact_law: unilateral
  platens: frictionless
  solver: auto
  stress:
    kp_over_km: [1, 25]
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
  tension_pm: [2.5e-4, 1.0e-3]
  stop_fraction: 0.5
  teeth: 5
  crack_strain: 6.0e-3
  tooth_spacing: geometric
study:
  sigma_yy_bins: {lo: -2.0, hi: 8.0, count: 100}
convergence:
  contact_gap: [0.0, 0.05]
  loadings: [tension, compression]
  stress:
    n_particles: 100
    seeds: [1]
    nodes_per_diameter: [8, 12, 16]
    rho_m: [0.05]
    kp_over_km: [25]
  fracture:
    n_particles: 100
    seeds: [1]
    nodes_per_diameter: [8, 12]
    rho_m: [0.12]
    kp_over_km: 25
    tension_pm: [1.0e-3]
    laws:  # the critical distance with the brittle law, the local criterion with 3 teeth
      - {critical_distance: 0.2, teeth: 1}
      - {critical_distance: 0.0, teeth: 3}
    loadings: [tension]
  dem:
    n_particles: 500
    seeds: [1]
    nodes_per_diameter: [8, 10]
    rho_m: [0.05]
    kp_over_km: [25]
    loadings: [compression]
# The gravel photograph (config/gravel.yaml) on an 8 x 8 corner at 10 nodes per diameter,
# fractured on a 6 x 6 corner.
gravel:
  image: "skimage:gravel"
  segment:
    pixel_size: 1.0
    unit: px
    input: photo
    smoothing: 1.0
    threshold: 0.46
    grains: bright
    min_distance: 6
    min_grain_area: 30
  lattice:
    nodes_per_diameter: 11
    rho_m: [0.12]
    rho_m_map: 0.12
    contact_gap: 0.05
    width: 8.0
    height: 8.0
  solve:
    kp_over_km: 25
  fracture:
    nodes_per_diameter: 11
    rho_m: 0.12
    width: 6.0
    height: 6.0
    tension_pm: 1.0e-3
    stop_fraction: 0.5
# The 3D corner: 50 spheres at 5 nodes per diameter (2e4 dofs a sample), its ladder at 4
# and 5.
spheres:
  n_particles: 50
  seeds: [1, 2]
  nodes_per_diameter: 5
  rho_m: [0.08, max]
  kp_over_km: [1, 25]
  contact_gap: 0.05
  ladder:
    seeds: [1]
    nodes_per_diameter: [4, 5]
    rho_m: [0.08]
    kp_over_km: [25]
  # The 3D fracture corner: one 50-sphere packing at 4 nodes per diameter, both loadings,
  # and a ladder from 3 (tension on to 5).
  fracture:
    n_particles: 50
    seeds: [1]
    nodes_per_diameter: 4
    rho_m: [0.08]
    tension_pm: [5.0e-4]
    ladder:
      seeds: [1]
      nodes_per_diameter: {tension: [3, 4, 5], compression: [3, 4]}
      rho_m: [0.08]
      tension_pm: [5.0e-4]
# The CT corner: two 50-sphere scans at 12 voxels per diameter, segmented and solved at 6
# nodes per diameter in both loadings (the narrowest grains kept, 130 voxels, are 3
# spacings wide there).
ct:
  n_particles: 50
  seeds: [1, 2]
  voxelize:
    voxels_per_diameter: 12
    grow: 1.08
    output: scan
    blur: 1.0
    noise: 0.1
  segment:
    pixel_size: 1.0
    unit: px
    min_distance: 3
    min_grain_area: 130
  lattice:
    nodes_per_diameter: 6
    rho_m: [0.08]
    rho_m_map: 0.08
    contact_gap: 0.05
  solve:
    kp_over_km: 25
  fracture:
    seeds: [1]
    nodes_per_diameter: 5
    rho_m: 0.08
    tension_pm: 1.0e-3
