# A CT volume end to end (config/ct.yaml): sphere packings -> synthetic CT scans -> grains
# segmented from them -> FCC lattices -> runs along z -> study -> figures, and the grains
# broken in tension and compression with their crack maps, under results/ct/.
# The packings are the 3D study's own files (rule spheres_pack).


rule ct_voxelize:
    input:
        CT_PACKING,
    output:
        CT_SCAN,
    log:
        "logs/ct/voxelize/n{n}_s{seed}.log",
    params:
        options=lambda wildcards: options(ct_section("voxelize")),
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Rendering a synthetic CT scan of sphere packing n{wildcards.n} s{wildcards.seed}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim voxelize {input} {params.options} --out {output} 2> {log}"


use rule gravel_segment as ct_segment with:
    input:
        CT_SCAN,
    output:
        CT_GRAINS,
    log:
        "logs/ct/segment/n{n}_s{seed}.log",
    params:
        image=lambda wildcards, input: input[0],
        options=lambda wildcards: options(ct_section("segment")),
    message:
        "Segmenting the scan {input} into grains"


use rule gravel_discretize as ct_discretize with:
    input:
        CT_GRAINS,
    output:
        CT_LATTICE,
    log:
        "logs/ct/discretize/n{n}_s{seed}_nd{nd}_rho_m{rho}.log",
    params:
        options=ct_lattice_options,
    message:
        "Discretizing the grains of scan n{wildcards.n} s{wildcards.seed} at {wildcards.nd} nodes per diameter, rho_m = {wildcards.rho}"


use rule gravel_solve as ct_solve with:
    input:
        CT_LATTICE,
    output:
        CT_RUN,
    log:
        "logs/ct/solve/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    message:
        "Solving the scan's lattice n{wildcards.n} s{wildcards.seed} rho_m {wildcards.rho} in {wildcards.loading} along z"


rule ct_summarize:
    input:
        CT_RUN,
    output:
        CT_SUMMARY,
    log:
        "logs/ct/summarize/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    params:
        bins=sigma_bins_option,
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Summarizing the scan's run n{wildcards.n} s{wildcards.seed} rho_m {wildcards.rho} {wildcards.loading}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim summarize {input} --sigma-yy-bins {params.bins} --seed {wildcards.seed}"
        " --out {output} 2> {log}"


use rule gravel_aggregate as ct_aggregate with:
    input:
        lambda wildcards: ct_files(CT_SUMMARY),
    output:
        "results/ct/study.nc",
    log:
        "logs/ct/aggregate.log",
    message:
        "Aggregating the scans' runs into {output}"


use rule gravel_segmentation_figure as ct_segmentation_figure with:
    input:
        grains=lambda wildcards: ct_map(CT_GRAINS),
        lattice=lambda wildcards: ct_map(CT_LATTICE),
    output:
        report("results/ct/figures/segmentation.png", caption="../report/ct.rst",
               category="CT"),
    log:
        "logs/ct/segmentation_figure.log",
    message:
        "Drawing a section of the first scan with its grains and matrix"


use rule spheres_section_figure as ct_section_figure with:
    input:
        lambda wildcards: ct_map(CT_RUN, wildcards.loading),
    output:
        png=report("results/ct/figures/section_{loading}.png", caption="../report/ct.rst",
                   category="CT"),
        pdf="results/ct/figures/section_{loading}.pdf",
    log:
        "logs/ct/section_figure_{loading}.log",
    message:
        "Drawing sigma_zz / sigma_bar on a section of the first scan's sample in {wildcards.loading}"


use rule gravel_pdfs_figure as ct_pdfs_figure with:
    input:
        "results/ct/study.nc",
    output:
        report("results/ct/figures/pdfs.png", caption="../report/ct.rst", category="CT"),
    log:
        "logs/ct/pdfs_figure.log",
    message:
        "Drawing the node and grain stress pdfs of the scans"


use rule gravel_fracture_discretize as ct_fracture_discretize with:
    input:
        CT_GRAINS,
    output:
        CT_FRACTURE_LATTICE,
    log:
        "logs/ct/fracture_discretize/n{n}_s{seed}_nd{nd}_rho_m{rho}.log",
    params:
        options=ct_lattice_options,
    message:
        "Discretizing the grains of scan n{wildcards.n} s{wildcards.seed} for fracture at {wildcards.nd} nodes per diameter"


use rule gravel_fracture as ct_fracture with:
    input:
        CT_FRACTURE_LATTICE,
    output:
        CT_FRACTURE,
    log:
        "logs/ct/fracture/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}_pm{pm}.log",
    params:
        options=fracture_options,
    message:
        "Fracture of scan n{wildcards.n} s{wildcards.seed}'s grains in {wildcards.loading} along z"


use rule gravel_crack_figure as ct_crack_figure with:
    input:
        ct_fracture_run,
    output:
        report("results/ct/figures/cracks_{loading}.png", caption="../report/ct.rst",
               category="CT"),
    log:
        "logs/ct/crack_figure_{loading}.log",
    message:
        "Drawing the crack map of the first scan's grains in {wildcards.loading}"
