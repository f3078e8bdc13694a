# The 3D study (snakemake spheres; docs/reproduction.md, "Three dimensions"): 100-sphere
# packings cemented at four matrix fractions, from thin bridges (0.04 leaves 3 % of the
# contacts unbridged at 8 nodes per diameter) to filled pores, three stiffness ratios,
# both loadings along z, three seeds, at 8 nodes per diameter (1.5e5 dofs a sample). The
# ladder gives the grid's resolution error (6 to 10 nodes per diameter, up to 3e5 dofs).
# The packing and solve sections' settings apply.
spheres:
  n_particles: 100
  seeds: [1, 2, 3]
  nodes_per_diameter: 8
  rho_m: [0.04, 0.08, 0.16, max]
  kp_over_km: [1, 5, 25]
  contact_gap: 0.05
  ladder:
    seeds: [1]
    nodes_per_diameter: [6, 8, 10]
    rho_m: [0.04, 0.16]
    kp_over_km: [25]
  # 3D fracture (snakemake fracture3d): 50-sphere packings at 5 nodes per diameter (2.2e4
  # dofs), thin and thick bridges, two interface thresholds, both loadings, three seeds,
  # with the fracture section's bond law (5 geometric teeth, the local criterion; in 3D the
  # thresholds hold per elongation strain, docs/model.md, "Fracture"). The ladder gives the
  # strength's resolution error at thin and thick bridges: compression at 4, 5 and 6 nodes
  # per diameter, tension, which converges more slowly, on to 7 (6e4 dofs).
  fracture:
    n_particles: 50
    seeds: [1, 2, 3]
    nodes_per_diameter: 5
    rho_m: [0.04, 0.16]
    tension_pm: [5.0e-4, 1.0e-3]
    ladder:
      seeds: [1]
      nodes_per_diameter: {tension: [4, 5, 6, 7], compression: [4, 5, 6]}
      rho_m: [0.04, 0.16]
      tension_pm: [5.0e-4]
