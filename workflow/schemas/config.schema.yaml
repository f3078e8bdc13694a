$schema: "https://json-schema.org/draft/2020-12/schema"
title: lemsim pipeline configuration
description: >
  Parameters of the lemsim study pipeline. Every key is checked before any job runs;
  unknown keys are errors. Lengths in mean particle diameters, stiffnesses in units of
  the packing's contact stiffness.
type: object
additionalProperties: false
properties:
  packing:
    description: Jammed disk packings by discrete-element isotropic compression (docs/model.md §1).
    type: object
    additionalProperties: false
    default: {}
    properties:
      diameter_ratio:
        description: d_max / d_min of the uniform diameter distribution (mean diameter 1).
        type: number
        minimum: 1
        default: 2.0
      pressure:
        description: Target confining pressure (2D, force per length); sets the mean overlap, about pressure / contact_stiffness.
        type: number
        exclusiveMinimum: 0
        default: 5.0e-5
      contact_stiffness:
        description: Normal (and tangential) contact stiffness k_n of the packing DEM.
        type: number
        exclusiveMinimum: 0
        default: 1.0
      friction:
        description: Coulomb friction coefficient between disks during compression.
        type: number
        minimum: 0
        default: 0.0
      force_tolerance:
        description: Static equilibrium criterion, largest residual force over the mean contact force.
        type: number
        exclusiveMinimum: 0
        default: 1.0e-7
      max_steps:
        description: Cap on the FIRE steps of one packing; exceeding it fails the job with the residual.
        type: integer
        minimum: 1
        default: 2000000
      samples:
        description: The packings to make, per study.
        type: object
        additionalProperties: false
        default: {}
        properties:
          stress:
            description: Packings for the lattice stress studies (about 500 particles).
            $ref: "#/$defs/sample_set"
            default: {n_particles: 500, seeds: [1, 2, 3, 4, 5]}
          dem:
            description: Packings for the lattice-versus-DEM force comparison (5000 particles).
            $ref: "#/$defs/sample_set"
            default: {n_particles: 5000, seeds: [1]}
          fracture:
            description: Packings for the event-driven fracture runs.
            $ref: "#/$defs/sample_set"
            default: {n_particles: 500, seeds: [1, 2]}
  lattice:
    description: Discretization of each packing on a triangular lattice (docs/model.md §2).
    type: object
    additionalProperties: false
    default: {}
    properties:
      stress:
        description: Lattices of the stress-study packings.
        $ref: "#/$defs/lattice_set"
        default: {nodes_per_diameter: 20, rho_m: [0.02, 0.06, 0.12, max]}
      dem:
        description: Lattices of the DEM-comparison packings.
        $ref: "#/$defs/lattice_set"
        default: {nodes_per_diameter: 10, rho_m: [0.05]}
      fracture:
        description: Lattices of the fracture packings.
        $ref: "#/$defs/lattice_set"
        default: {nodes_per_diameter: 10, rho_m: [0.05, 0.12, max]}
      contact_gap:
        description: >
          Contact zones g in mean diameters: a pore node whose gap between the two nearest
          grain surfaces is below g joins its nearest grain, so that grains closer than g
          meet in a contact zone (pp bonds) of a resolution-independent width, and the
          matrix fills only gaps from g up (rho_m stays exact). 0 is the paper's model,
          whose tension modulus grows without limit under refinement (docs/model.md,
          "Contact zones").
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.0
  solve:
    description: Elastic equilibrium of every lattice under uniaxial loading (docs/model.md §3-§6).
    type: object
    additionalProperties: false
    default: {}
    properties:
      loadings:
        description: Loadings to run on every lattice.
        type: array
        minItems: 1
        uniqueItems: true
        items:
          enum: [tension, compression]
        default: [tension, compression]
      strain:
        description: Magnitude of the imposed strain (the solution is linear in it from the unstressed state).
        type: number
        exclusiveMinimum: 0
        default: 1.0e-3
      contact_law:
        description: unilateral (contact bonds carry compression only) or bilateral (symmetric linear lattice).
        enum: [unilateral, bilateral]
        default: unilateral
      platens:
        description: frictionless (u_x free on the platen rows but one node) or clamped (u_x = 0).
        enum: [frictionless, clamped]
        default: frictionless
      solver:
        description: Linear solver; auto picks MKL PARDISO when installed (lemsim[fast]), else SuperLU or pyamg.
        enum: [auto, direct, amg, pardiso, cholmod, superlu]
        default: auto
      tolerance:
        description: Equilibrium, out-of-balance force on the free dofs over the norm of the platen reactions.
        type: number
        exclusiveMinimum: 0
        default: 1.0e-9
      regularization:
        description: Proximal stiffness per dof over the smallest bond stiffness (docs/model.md §4, at most 1e-9); pins floppy modes.
        type: number
        exclusiveMinimum: 0
        maximum: 1.0e-9
        default: 1.0e-9
      k_pm:
        description: Interface bond stiffness; null for the harmonic mean 2 k_p k_m / (k_p + k_m).
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      k_pp:
        description: Contact bond stiffness; null for k_p.
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      stress:
        description: Stiffness ratios for the stress-study lattices.
        $ref: "#/$defs/stiffness_set"
        default: {kp_over_km: [1, 5, 25]}
      dem:
        description: Stiffness ratios for the DEM-comparison lattices.
        $ref: "#/$defs/stiffness_set"
        default: {kp_over_km: [25]}
  dem:
    description: >
      Cohesive discrete elements on the DEM-comparison lattices (docs/model.md §7), one run per
      loading, compared with the lattice runs of solve.dem.kp_over_km.
    type: object
    additionalProperties: false
    default: {}
    properties:
      k_n:
        description: Normal contact stiffness.
        type: number
        exclusiveMinimum: 0
        default: 1.0
      k_t:
        description: Tangential contact stiffness; null for k_n.
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      friction:
        description: Coulomb coefficient mu in |f_t| <= mu f_n + c_t.
        type: number
        minimum: 0
        default: 0.4
      cohesion:
        description: Tangential cohesion c_t of a bonded contact; null for no limit (nothing slides while bonded).
        type: [number, "null"]
        minimum: 0
        default: null
      tensile_strength:
        description: Tension at which a bond breaks; null for unbreakable bonds.
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      method:
        description: md (damped explicit dynamics) or static (one sparse solve, valid while nothing slides).
        enum: [md, static]
        default: md
      force_tolerance:
        description: Equilibrium, largest net force on a free dof over the mean |f_n|.
        type: number
        exclusiveMinimum: 0
        default: 1.0e-6
      max_steps:
        description: Cap on the dynamics steps of one increment.
        type: integer
        minimum: 1
        default: 2000000
      increments:
        description: Steps of the platen displacement, each relaxed to equilibrium.
        type: integer
        minimum: 1
        default: 1
  fracture:
    description: >
      Event-driven elastic-brittle fracture of the fracture lattices (docs/model.md §3-§4); strain,
      contact law, platens, solver and tolerances come from the solve section.
    type: object
    additionalProperties: false
    default: {}
    properties:
      loadings:
        description: Loadings of the fracture runs.
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [tension, compression]}
        default: [tension, compression]
      kp_over_km:
        description: Particle over matrix bond stiffness k_p / k_m of the fracture runs.
        type: number
        exclusiveMinimum: 0
        default: 25
      tension_pm:
        description: >
          Interface (particle-matrix) tensile thresholds, in units of k_m times the lattice
          spacing: one run per value (the grid's interface-strength axis).
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: number, exclusiveMinimum: 0}
        default: [2.5e-4, 5.0e-4, 1.0e-3]
      tension_p:
        description: Tension threshold of the particle bonds, a force in units of k_m times the lattice spacing.
        type: number
        exclusiveMinimum: 0
        default: 0.005
      tension_m:
        description: Tension threshold of the matrix bonds, a force in units of k_m times the lattice spacing.
        type: number
        exclusiveMinimum: 0
        default: 0.001
      tension_pp:
        description: Tension threshold of the contact (particle-particle) bonds, a force in units of k_m times the lattice spacing (acts only under contact_law bilateral).
        type: number
        exclusiveMinimum: 0
        default: 0.005
      compression_p:
        description: Compression threshold of the particle bonds, a force in units of k_m times the lattice spacing.
        type: number
        exclusiveMinimum: 0
        default: 0.05
      compression_m:
        description: Compression threshold of the matrix bonds, a force in units of k_m times the lattice spacing.
        type: number
        exclusiveMinimum: 0
        default: 0.01
      compression_pm:
        description: Compression threshold of the interface (particle-matrix) bonds, a force in units of k_m times the lattice spacing.
        type: number
        exclusiveMinimum: 0
        default: 0.005
      compression_pp:
        description: Compression threshold of the contact (particle-particle) bonds, a force in units of k_m times the lattice spacing.
        type: number
        exclusiveMinimum: 0
        default: 0.05
      stop_fraction:
        description: The run stops once the stress that softening names falls below this fraction of the peak (0 runs until the sample disconnects).
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.1
      max_events:
        description: Cap on the broken bonds of one run (reaching it ends the run with status max_events).
        type: integer
        minimum: 1
        default: 100000
      refactor_period:
        description: Low-rank modifications (breaks, contact changes) held against one factorization before it is refactorized; also the columns cached for the bonds likely to change next (16 bytes a dof per unit).
        type: integer
        minimum: 1
        default: 128
      critical_distance:
        description: Radius, in mean diameters, of the disk over which a bond's force is averaged (same class and orientation) before it meets its threshold; 0, or any value up to the lattice spacing, is the local criterion (docs/model.md, "Fracture").
        type: number
        minimum: 0
        default: 0.0
      average_over:
        description: Which bonds the critical-distance average counts, "intact" (their forces) or "all" (broken bonds too, with the force they would carry intact at their elongation; docs/model.md, "Objective fracture").
        type: string
        enum: [intact, all]
        default: intact
      softening:
        description: Which stress stop_fraction watches, "next_break" (the stress at the next break) or "held_strain" (the stress carried at the largest strain reached so far, as under displacement control; docs/model.md, "Objective fracture").
        type: string
        enum: [next_break, held_strain]
        default: next_break
      teeth:
        description: Teeth of the saw-tooth bond law in tension; 1 is elastic-brittle (a bond breaks at its threshold), n > 1 steps a bond down n - 1 teeth of a linear softening line before it breaks (docs/model.md, "Objective fracture").
        type: integer
        minimum: 1
        default: 1
      crack_opening:
        description: Elongation, in mean diameters, at which the saw-tooth law's softening line reaches zero force (each bond dissipates F_t crack_opening / 2, at every resolution); above every softening bond's elastic limit. With teeth > 1, this or crack_strain (not both) is required.
        type: number
        minimum: 0
        default: 0.0
      crack_strain:
        description: The crack opening as a multiple of the lattice spacing (crack_opening = crack_strain x spacing), the same ductility for every bond at every resolution (docs/model.md, "The ductility ladder"); above every softening bond's elastic strain F_t / (k a). With teeth > 1, this or crack_opening (not both) is required.
        type: number
        minimum: 0
        default: 0.0
      tooth_spacing:
        description: Where the saw-tooth's corners lie on its softening line, "uniform" (equally spaced in elongation and force) or "geometric" (elongations in geometric progression from the elastic limit to the line's end, so that every step down keeps about the same share of the bond's force; docs/model.md, "Where the teeth lie").
        type: string
        enum: [uniform, geometric]
        default: uniform
  study:
    description: Aggregation of the stress-study runs into results/study.nc and the figures.
    type: object
    additionalProperties: false
    default: {}
    properties:
      sigma_yy_bins:
        description: Fixed bins of sigma_yy / sigma_bar for every pdf (count equal bins on [lo, hi]).
        type: object
        additionalProperties: false
        properties:
          lo: {type: number, description: lower edge}
          hi: {type: number, description: upper edge}
          count: {type: integer, minimum: 2, description: number of bins}
        required: [lo, hi, count]
        default: {lo: -2.0, hi: 8.0, count: 100}
  gravel:
    description: >
      A real image end to end (snakemake gravel, config/gravel.yaml): an image segmented
      into grains (lemsim segment), cemented at each rho_m, solved in both loadings with the
      solve section's settings, summarized into results/gravel/study.nc, and fractured.
    type: object
    additionalProperties: false
    required: [image, segment, lattice, solve, fracture]
    properties:
      image:
        description: The image, a file path or skimage:gravel / skimage:coins.
        type: string
        minLength: 1
      segment:
        $ref: "#/$defs/segment_set"
      lattice:
        description: The stress runs' lattices.
        type: object
        additionalProperties: false
        required: [nodes_per_diameter, rho_m, rho_m_map]
        properties:
          nodes_per_diameter: {type: integer, minimum: 2, description: Lattice nodes per mean grain diameter.}
          rho_m:
            description: Matrix fractions, one lattice each; max fills every pore.
            type: array
            minItems: 1
            uniqueItems: true
            items:
              oneOf:
                - {type: number, minimum: 0}
                - const: max
          rho_m_map: {description: The rho_m of the maps (one of rho_m)., oneOf: [{type: number, minimum: 0}, {const: max}]}
          contact_gap: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.0, description: Contact zones (lattice.contact_gap).}
          width: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: Width cut from the bottom left; null for the whole image.}
          height: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: Height cut from the bottom left; null for the whole image.}
      solve:
        description: The stress runs' stiffness ratio (the other settings are the solve section's).
        type: object
        additionalProperties: false
        required: [kp_over_km]
        properties:
          kp_over_km: {type: number, exclusiveMinimum: 0, description: k_p / k_m.}
      fracture:
        description: One fracture run per loading on a corner of the sample; other thresholds are the fracture section's.
        type: object
        additionalProperties: false
        required: [nodes_per_diameter, rho_m, tension_pm]
        properties:
          nodes_per_diameter: {type: integer, minimum: 2, description: Lattice nodes per mean grain diameter.}
          rho_m: {description: Matrix fraction., oneOf: [{type: number, minimum: 0}, {const: max}]}
          width: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: Width of the corner; null for the whole image.}
          height: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: Height of the corner; null for the whole image.}
          tension_pm: {type: number, exclusiveMinimum: 0, description: Interface tensile threshold (k_m a).}
          stop_fraction: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.3, description: Stop when the stress falls below this fraction of the peak.}
          critical_distance: {type: number, minimum: 0, default: 0.0, description: Critical distance of the fracture criterion (fracture.critical_distance).}
  spheres:
    description: >
      The 3D study (snakemake spheres, config/3d.yaml): jammed sphere packings (lemsim pack
      --dimension 3), FCC lattices at each rho_m, solved along z in the solve section's
      loadings and settings at each k_p / k_m, summarized into results/3d/study.nc (bins of
      study.sigma_yy_bins, here of sigma_zz / sigma_bar), its figures, and a resolution
      ladder into results/3d/convergence.nc; under results/3d/. The packing section's
      settings apply (friction must be 0 in 3D).
    type: object
    additionalProperties: false
    required: [n_particles, seeds, nodes_per_diameter, rho_m, kp_over_km, contact_gap, ladder]
    properties:
      n_particles:
        description: Number of spheres in each packing.
        type: integer
        minimum: 2
      seeds:
        description: Random seeds, one packing each (error bars over them).
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 0}
      nodes_per_diameter:
        description: Lattice nodes per mean sphere diameter of the grid (spacing 1 / n_d).
        type: integer
        minimum: 2
      rho_m:
        description: Matrix fractions of the sample volume; 'max' fills every pore.
        type: array
        minItems: 1
        uniqueItems: true
        items:
          oneOf:
            - type: number
              minimum: 0
            - const: max
      kp_over_km:
        description: Particle over matrix bond stiffness k_p / k_m, one run per value.
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: number, exclusiveMinimum: 0}
      contact_gap:
        description: Contact-zone gap in mean diameters (lattice.contact_gap), grid and ladder.
        type: number
        minimum: 0
        exclusiveMaximum: 1
      fracture:
        description: >
          The 3D fracture grid (snakemake fracture3d): fracture runs of sphere packings at
          each rho_m and interface threshold in the fracture section's loadings, with its
          bond law and k_p / k_m, collected into results/3d/fracture_study.nc, and a
          resolution ladder of the strength into results/3d/fracture_convergence.nc.
        type: object
        additionalProperties: false
        required: [n_particles, seeds, nodes_per_diameter, rho_m, tension_pm, ladder]
        properties:
          n_particles: {type: integer, minimum: 2, description: Number of spheres in each packing.}
          seeds:
            description: Random seeds, one packing each.
            type: array
            minItems: 1
            uniqueItems: true
            items: {type: integer, minimum: 0}
          nodes_per_diameter: {type: integer, minimum: 2, description: Lattice nodes per mean diameter of the grid.}
          rho_m:
            description: Matrix fractions; max fills every pore.
            type: array
            minItems: 1
            uniqueItems: true
            items:
              oneOf:
                - {type: number, minimum: 0}
                - const: max
          tension_pm:
            description: Interface tensile thresholds (k_m a), one run each.
            type: array
            minItems: 1
            uniqueItems: true
            items: {type: number, exclusiveMinimum: 0}
          ladder:
            description: The strength's resolution ladder; the run at the grid's resolution is the grid's own.
            type: object
            additionalProperties: false
            required: [seeds, nodes_per_diameter, rho_m, tension_pm]
            properties:
              seeds:
                type: array
                minItems: 1
                uniqueItems: true
                items: {type: integer, minimum: 0}
              nodes_per_diameter:
                description: >
                  At least 2 increasing resolutions holding the grid's, for every loading; or
                  one such list per loading of the fracture section (tension's strength
                  converges more slowly than compression's and is cheaper to refine).
                oneOf:
                  - $ref: "#/$defs/fracture_rungs"
                  - type: object
                    additionalProperties: false
                    minProperties: 1
                    properties:
                      tension: {$ref: "#/$defs/fracture_rungs"}
                      compression: {$ref: "#/$defs/fracture_rungs"}
              rho_m:
                type: array
                minItems: 1
                uniqueItems: true
                items:
                  oneOf:
                    - {type: number, minimum: 0}
                    - const: max
              tension_pm:
                type: array
                minItems: 1
                uniqueItems: true
                items: {type: number, exclusiveMinimum: 0}
      ladder:
        description: >
          The resolution ladder (results/3d/convergence.nc): the grid's first samples at
          increasing nodes per diameter; the run at the grid's resolution is the grid's own.
        type: object
        additionalProperties: false
        required: [seeds, nodes_per_diameter, rho_m, kp_over_km]
        properties:
          seeds:
            description: Seeds of the ladder's packings (the grid's sample size).
            type: array
            minItems: 1
            uniqueItems: true
            items: {type: integer, minimum: 0}
          nodes_per_diameter:
            description: At least 2 increasing resolutions.
            type: array
            minItems: 2
            uniqueItems: true
            items: {type: integer, minimum: 2}
          rho_m:
            description: Matrix fractions of the ladder.
            type: array
            minItems: 1
            uniqueItems: true
            items:
              oneOf:
                - type: number
                  minimum: 0
                - const: max
          kp_over_km:
            description: k_p / k_m of the ladder.
            type: array
            minItems: 1
            uniqueItems: true
            items: {type: number, exclusiveMinimum: 0}
  ct:
    description: >
      A CT volume end to end (snakemake ct, config/ct.yaml): the 3D study's sphere packings
      (lemsim pack --dimension 3, the packing section's settings) rendered into synthetic CT
      scans (lemsim voxelize), segmented back into grains (lemsim segment), cemented at each
      rho_m on FCC lattices, solved along z in the solve section's loadings, summarized
      into results/ct/study.nc with its figures, and (its fracture part) broken in tension and
      compression with crack maps; under results/ct/.
    type: object
    additionalProperties: false
    required: [n_particles, seeds, voxelize, segment, lattice, solve]
    properties:
      n_particles:
        description: Number of spheres in each packing.
        type: integer
        minimum: 2
      seeds:
        description: Random seeds, one packing and one scan each (error bars over them).
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 0}
      voxelize:
        description: lemsim voxelize options (lemsim.params.ScanParams).
        type: object
        additionalProperties: false
        properties:
          voxels_per_diameter: {type: integer, minimum: 4, default: 16, description: Voxels per mean diameter.}
          grow: {type: number, minimum: 1, maximum: 1.5, default: 1.0, description: Radii times this before rendering; overlaps cut by the nearest centre (faceted grains).}
          output: {enum: [labels, scan], default: labels, description: Integer labels or an 8-bit CT-like scan.}
          blur: {type: number, minimum: 0, default: 1.0, description: Gaussian point spread of the scan, voxels.}
          noise: {type: number, minimum: 0, default: 0.1, description: Gaussian noise of the scan, in units of the grain-pore contrast.}
          seed: {type: integer, minimum: 0, default: 0, description: Seed of the noise.}
      segment:
        $ref: "#/$defs/segment_set"
      lattice:
        description: The stress runs' FCC lattices.
        type: object
        additionalProperties: false
        required: [nodes_per_diameter, rho_m, rho_m_map]
        properties:
          nodes_per_diameter: {type: integer, minimum: 2, description: Lattice nodes per mean grain diameter (measured on the segmented grains).}
          rho_m:
            description: Matrix fractions, one lattice each; max fills every pore.
            type: array
            minItems: 1
            uniqueItems: true
            items:
              oneOf:
                - {type: number, minimum: 0}
                - const: max
          rho_m_map: {description: The rho_m of the figures' sample (one of rho_m)., oneOf: [{type: number, minimum: 0}, {const: max}]}
          contact_gap: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.0, description: Contact zones (lattice.contact_gap).}
      solve:
        description: The stress runs' stiffness ratio (the other settings are the solve section's).
        type: object
        additionalProperties: false
        required: [kp_over_km]
        properties:
          kp_over_km: {type: number, exclusiveMinimum: 0, description: k_p / k_m.}
      fracture:
        description: >
          Fracture of the segmented grains (optional): the first seeds' grain maps cemented
          at one rho_m on an FCC lattice and broken in the fracture section's loadings, with
          its bond law and k_p / k_m (lemsim fracture), and their crack maps.
        type: object
        additionalProperties: false
        required: [seeds, nodes_per_diameter, rho_m, tension_pm]
        properties:
          seeds:
            description: Which scans (of the seeds above) are fractured.
            type: array
            minItems: 1
            uniqueItems: true
            items: {type: integer, minimum: 0}
          nodes_per_diameter: {type: integer, minimum: 2, description: Lattice nodes per mean grain diameter of the fracture lattices.}
          rho_m: {description: Their matrix fraction; max fills every pore., oneOf: [{type: number, minimum: 0}, {const: max}]}
          tension_pm: {type: number, exclusiveMinimum: 0, description: The interface's tensile threshold (k_m a).}
  convergence:
    description: >
      The resolution-convergence study (snakemake convergence): the same samples at a ladder
      of nodes per diameter, for each contact-zone gap of contact_gap, collected into
      results/convergence.nc with figures of every observable against the resolution. Its
      solves take the solve section's settings, its fracture runs the fracture section's
      thresholds; it writes under results/convergence/g<contact_gap>/.
    type: object
    additionalProperties: false
    required: [contact_gap, loadings]
    properties:
      contact_gap:
        description: Contact-zone gaps to compare (lattice.contact_gap), one tree each.
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: number, minimum: 0, exclusiveMaximum: 1}
      loadings:
        description: Loadings of the stress and DEM parts.
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [tension, compression]}
      stress:
        description: Stress observables (modulus, sigma_yy width and tail) of run summaries.
        allOf:
          - $ref: "#/$defs/ladder_set"
          - required: [kp_over_km]
      dem:
        description: Lattice-versus-DEM force comparison (KS distances, beta, pairs in tension).
        allOf:
          - $ref: "#/$defs/ladder_set"
          - required: [kp_over_km]
      fracture:
        description: Fracture observables (peak stress and strain, events, broken fractions).
        allOf:
          - $ref: "#/$defs/ladder_set"
          - required: [kp_over_km, tension_pm]
$defs:
  ladder_set:
    type: object
    additionalProperties: false
    required: [n_particles, seeds, nodes_per_diameter, rho_m]
    properties:
      n_particles:
        description: Number of disks in each packing.
        type: integer
        minimum: 2
      seeds:
        description: Random seeds, one packing each (error bars over them).
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 0}
      nodes_per_diameter:
        description: The resolution ladder, at least 2 increasing values.
        type: array
        minItems: 2
        uniqueItems: true
        items: {type: integer, minimum: 2}
      rho_m:
        description: Matrix fractions (the same at every resolution); 'max' fills every pore.
        type: array
        minItems: 1
        uniqueItems: true
        items:
          oneOf:
            - type: number
              minimum: 0
            - const: max
      kp_over_km:
        description: k_p / k_m, a list for stress and dem, one number for fracture.
        oneOf:
          - type: number
            exclusiveMinimum: 0
          - type: array
            minItems: 1
            uniqueItems: true
            items: {type: number, exclusiveMinimum: 0}
      tension_pm:
        description: Interface tensile thresholds of the fracture part (k_m a).
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: number, exclusiveMinimum: 0}
      laws:
        description: The fracture part's bond laws, each a critical_distance (mean diameters) with its teeth (1 elastic-brittle, more the saw-tooth with the fracture section's crack_opening or crack_strain and tooth_spacing), either defaulting to the fracture section's; the fracture section's one law when absent. Distinct pairs.
        type: array
        minItems: 1
        items:
          type: object
          additionalProperties: false
          properties:
            critical_distance: {type: number, minimum: 0}
            teeth: {type: integer, minimum: 1}
      loadings:
        description: Loadings of this part; the section's loadings when absent.
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [tension, compression]}
  fracture_rungs:
    description: At least 2 increasing resolutions (lattice nodes per mean diameter).
    type: array
    minItems: 2
    uniqueItems: true
    items: {type: integer, minimum: 2}
  stiffness_set:
    type: object
    additionalProperties: false
    required: [kp_over_km]
    properties:
      kp_over_km:
        description: Particle over matrix bond stiffness k_p / k_m, one run per value.
        type: array
        minItems: 1
        uniqueItems: true
        items:
          type: number
          exclusiveMinimum: 0
  lattice_set:
    type: object
    additionalProperties: false
    required: [nodes_per_diameter, rho_m]
    properties:
      nodes_per_diameter:
        description: Lattice nodes per mean particle diameter (spacing 1 / n_d).
        type: integer
        minimum: 2
      rho_m:
        description: >
          Matrix fractions of the whole sample area; 'max' fills every pore. The paper's
          rho_m ~ 0 is the thinnest bridges that still cement (nearly) every contact, which
          depends on the resolution: about 0.02 at 20 nodes per diameter, 0.05 at 10 (the
          lattice file counts the contact pairs left without a bridge).
        type: array
        minItems: 1
        uniqueItems: true
        items:
          oneOf:
            - type: number
              minimum: 0
            - const: max
  sample_set:
    type: object
    additionalProperties: false
    required: [n_particles, seeds]
    properties:
      n_particles:
        description: Number of disks in each packing.
        type: integer
        minimum: 2
      seeds:
        description: Random seeds, one packing each.
        type: array
        minItems: 1
        uniqueItems: true
        items:
          type: integer
          minimum: 0
  segment_set:
    description: lemsim segment options (lemsim.params.SegmentParams).
    type: object
    additionalProperties: false
    required: [pixel_size]
    properties:
      pixel_size:
        description: Side of a pixel in unit (required).
        type: number
        exclusiveMinimum: 0
      unit:
        description: Unit of pixel_size; d_mean (already in mean grain diameters) or a length name, the mean diameter then measured.
        type: string
        minLength: 1
        default: d_mean
      input:
        description: photo (segmented), mask (two values, split into grains) or labels (integer labels, 0 pore).
        enum: [photo, mask, labels]
        default: photo
      smoothing:
        description: Gaussian smoothing before the threshold, pixels.
        type: number
        minimum: 0
        default: 1.0
      threshold:
        description: otsu, or the fraction of the smoothed intensity range above its minimum.
        oneOf:
          - const: otsu
          - {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
        default: otsu
      grains:
        description: Grains lighter (bright) or darker (dark) than the pores.
        enum: [bright, dark]
        default: bright
      min_distance:
        description: Smallest distance between two grain centres, pixels.
        type: integer
        minimum: 1
        default: 6
      min_grain_area:
        description: Grains of fewer pixels merge into a neighbour or become pore.
        type: integer
        minimum: 1
        default: 20
