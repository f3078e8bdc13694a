# A CT volume end to end (`snakemake -c2 ct`). No package installable here ships a CT scan
# of a granular or cemented material, so the scans are the project's own: the 3D study's
# sphere packings, grown by 8 % so that neighbours press into each other along flat faces
# (faceted grains, as in a sintered or pressure-solved sandstone: solid fraction 0.79
# against the packing's 0.65), rendered at 16 voxels per diameter with a point spread of
# one voxel and noise of a tenth of the contrast (lemsim voxelize), then segmented back
# without knowledge of the grains (Otsu's threshold, the distance-transform watershed,
# the mean diameter measured on the segmented grains) and cemented on FCC lattices.
# Lengths in mean grain diameters unless said otherwise.
ct:
  n_particles: 100
  seeds: [1, 2, 3]
  # lemsim voxelize options (lemsim.params.ScanParams).
  voxelize:
    voxels_per_diameter: 16
    grow: 1.08
    output: scan
    blur: 1.0
    noise: 0.1
  # lemsim segment options (lemsim.params.SegmentParams): the pixel size in voxels, so that
  # the mean diameter is measured; maxima 4 voxels apart (a quarter of a mean diameter)
  # split the grains pressed together; grains under 200 voxels (a sphere of 0.45 mean
  # diameters) are slivers cut by the box and merge into a neighbour or become pore.
  segment:
    pixel_size: 1.0
    unit: px
    input: photo
    smoothing: 1.0
    threshold: otsu
    grains: bright
    min_distance: 4
    min_grain_area: 200
  # The stress runs at the 3D study's 8 nodes per diameter (half a voxel a spacing).
  lattice:
    nodes_per_diameter: 8
    rho_m: [0.04, 0.08, 0.16]
    rho_m_map: 0.08
    contact_gap: 0.05
  solve:
    kp_over_km: 25
  # Fracture of the first scan's grains at the 3D fracture grid's 5 nodes per diameter
  # (config/3d.yaml), cemented at rho_m 0.08, with the fracture section's bond law: strength
  # in tension and compression along z, debonded fractions per bond class, crack maps.
  fracture:
    seeds: [1]
    nodes_per_diameter: 5
    rho_m: 0.08
    tension_pm: 1.0e-3
