# A real image end to end: scikit-image's photograph of gravel (512 x 512 pixels) segmented
# into grains, cemented at several matrix fractions, loaded in tension and compression, and
# fractured (`snakemake -c2 gravel`). Lengths in mean grain diameters unless said otherwise.
gravel:
  # An image file (PNG, TIFF, ...) or skimage:gravel, skimage:coins.
  image: "skimage:gravel"
  # lemsim segment options (lemsim.params.SegmentParams), tuned on this photograph: the
  # shaded faces of the stones sit near the middle of the intensity range, so a fixed
  # threshold of 0.46 keeps them in the grains where Otsu's (0.52) cuts them off, and
  # maxima 6 pixels apart split touching stones without cutting elongated ones in two.
  segment:
    pixel_size: 1.0
    unit: px
    input: photo
    smoothing: 1.0
    threshold: 0.46
    grains: bright
    min_distance: 6
    min_grain_area: 30
  # The stress runs: the whole image at nodes_per_diameter (width/height null), each rho_m
  # in both loadings; rho_m_map is the matrix fraction of the maps. 40 nodes per diameter
  # (0.46 pixel a spacing): the tension modulus moves by +13 % from 20 to 28 and +8 % from
  # 28 to 40, by +1 % from 40 to 56 on a corner (docs/images.md); widths and tails settle
  # by 28.
  lattice:
    nodes_per_diameter: 40
    rho_m: [0.05, 0.12, 0.2]
    rho_m_map: 0.12
    contact_gap: 0.05
    width: null
    height: null
  solve:
    kp_over_km: 25
  # Fracture of a 10 x 10 corner (about 100 grains; width x height from the bottom left),
  # at the fracture grid's 20 nodes per diameter and bond law (the fracture section's).
  fracture:
    nodes_per_diameter: 20
    rho_m: 0.12
    width: 10.0
    height: 10.0
    tension_pm: 1.0e-3
    stop_fraction: 0.3
