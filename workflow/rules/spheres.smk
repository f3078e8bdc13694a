# The 3D study (config/3d.yaml): sphere packings -> FCC lattices -> runs along z -> study and
# resolution ladder -> figures, under results/3d/; the 2D grid's own rules on their paths.


use rule pack as spheres_pack with:
    output:
        SPHERE_PACKING,
    log:
        "logs/3d/pack/n{n}_s{seed}.log",
    benchmark:
        "results/benchmarks/3d/pack/n{n}_s{seed}.tsv"
    params:
        options=sphere_pack_options,
    message:
        "Packing {wildcards.n} spheres by DEM isotropic compression, seed {wildcards.seed}"


use rule discretize as spheres_discretize with:
    input:
        SPHERE_PACKING,
    output:
        SPHERE_LATTICE,
    log:
        "logs/3d/discretize/n{n}_s{seed}_nd{nd}_rho_m{rho}.log",
    benchmark:
        "results/benchmarks/3d/discretize/n{n}_s{seed}_nd{nd}_rho_m{rho}.tsv"
    params:
        contact_gap=lambda wildcards: spheres_section("contact_gap"),
    message:
        "Discretizing sphere packing n{wildcards.n} s{wildcards.seed} at {wildcards.nd} nodes per diameter, rho_m = {wildcards.rho}"


use rule solve as spheres_solve with:
    input:
        SPHERE_LATTICE,
    output:
        SPHERE_RUN,
    log:
        "logs/3d/solve/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    benchmark:
        "results/benchmarks/3d/solve/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.tsv"
    message:
        "Solving 3D lattice n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} in {wildcards.loading} along z, k_p/k_m = {wildcards.kp}"


use rule summarize as spheres_summarize with:
    input:
        SPHERE_RUN,
    output:
        SPHERE_SUMMARY,
    log:
        "logs/3d/summarize/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    message:
        "Summarizing 3D run n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} {wildcards.loading} k_p/k_m {wildcards.kp}"


rule spheres_aggregate:
    input:
        lambda wildcards: sphere_files(SPHERE_SUMMARY),
    output:
        "results/3d/study.nc",
    log:
        "logs/3d/aggregate.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Aggregating the 3D run summaries into {output}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim aggregate {input} --out {output} 2> {log}"


rule spheres_convergence:
    input:
        lambda wildcards: sphere_files(SPHERE_SUMMARY, ladder=True),
    output:
        "results/3d/convergence.nc",
    log:
        "logs/3d/convergence.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Collecting the 3D resolution ladder into {output}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim convergence --summaries {input} --out {output} 2> {log}"


rule spheres_section_figure:
    input:
        lambda wildcards: sphere_map_run(),
    output:
        png=report("results/3d/figures/section.png", caption="../report/spheres.rst",
                   category="3D"),
        pdf="results/3d/figures/section.pdf",
    log:
        "logs/3d/section_figure.log",
    resources:
        mem_mb=4000,
        runtime=5,
    message:
        "Drawing sigma_zz / sigma_bar on the mid-plane section of the 3D map run"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure section {input} --out {output.png} {output.pdf} 2> {log}"


rule spheres_pdf_figure:
    input:
        "results/3d/study.nc",
    output:
        png=report("results/3d/figures/{fig}.png", caption="../report/spheres.rst",
                   category="3D"),
        pdf="results/3d/figures/{fig}.pdf",
    log:
        "logs/3d/{fig}.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Drawing the 3D analogue of the paper's {wildcards.fig}: pdfs of sigma_zz / sigma_bar"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure {wildcards.fig} {input} --out {output.png} {output.pdf} 2> {log}"


rule spheres_convergence_figure:
    input:
        "results/3d/convergence.nc",
    output:
        png=report("results/3d/figures/convergence/{observable}.png",
                   caption="../report/spheres.rst", category="3D"),
        pdf="results/3d/figures/convergence/{observable}.pdf",
    log:
        "logs/3d/convergence_figure_{observable}.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "3D resolution ladder of {wildcards.observable}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure convergence {input} --observable {wildcards.observable}"
        " --out {output.png} {output.pdf} 2> {log}"


rule dimensions_figure:
    input:
        two="results/study.nc",
        three="results/3d/study.nc",
    output:
        png=report("results/figures/dimensions.png", caption="../report/spheres.rst",
                   category="3D"),
        pdf="results/figures/dimensions.pdf",
    log:
        "logs/figure/dimensions.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Drawing the 2D and 3D widths, tails and moduli against rho_m"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure dimensions {input.two} {input.three} --out {output.png} {output.pdf}"
        " 2> {log}"


# 3D fracture (config/3d.yaml, spheres.fracture): the 2D fracture rules on the 3D lattices.


use rule fracture as spheres_fracture with:
    input:
        SPHERE_LATTICE,
    output:
        SPHERE_FRACTURE,
    log:
        "logs/3d/fracture/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}_pm{pm}.log",
    benchmark:
        "results/benchmarks/3d/fracture/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}_pm{pm}.tsv"
    message:
        "Fracture of 3D lattice n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} in {wildcards.loading} along z, interface threshold {wildcards.pm}"


use rule crack_figure as spheres_crack_figure with:
    input:
        SPHERE_FRACTURE,
    output:
        report(SPHERE_CRACK_MAP, caption="../report/spheres.rst", category="3D",
               subcategory="Crack maps"),
    log:
        "logs/3d/crack_figure/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}_pm{pm}.log",
    message:
        "Crack map of 3D fracture run n{wildcards.n} s{wildcards.seed} rho_m {wildcards.rho} {wildcards.loading} interface {wildcards.pm}"


use rule fracture_summary as spheres_fracture_summary with:
    input:
        lambda wildcards: sphere_fracture_files(SPHERE_FRACTURE),
    output:
        "results/3d/fracture_study.nc",
    log:
        "logs/3d/fracture_summary.log",
    message:
        "Combining the 3D fracture runs into {output}"


use rule strength_figure as spheres_strength_figure with:
    input:
        "results/3d/fracture_study.nc",
    output:
        png=report("results/3d/figures/strength.png", caption="../report/spheres.rst",
                   category="3D", subcategory="Fracture"),
        pdf="results/3d/figures/strength.pdf",
    log:
        "logs/3d/strength_figure.log",
    message:
        "Drawing the 3D strength against rho_m and the interface threshold"


use rule response_figure as spheres_response_figure with:
    input:
        lambda wildcards: sphere_fracture_files(SPHERE_FRACTURE, first_seed=True),
    output:
        png=report("results/3d/figures/response.png", caption="../report/spheres.rst",
                   category="3D", subcategory="Fracture"),
        pdf="results/3d/figures/response.pdf",
    log:
        "logs/3d/response_figure.log",
    message:
        "Drawing the response curves of the first 3D fracture seed"


rule spheres_fracture_convergence:
    input:
        lambda wildcards: sphere_fracture_files(SPHERE_FRACTURE, ladder=True),
    output:
        "results/3d/fracture_convergence.nc",
    log:
        "logs/3d/fracture_convergence.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Collecting the 3D fracture ladder into {output}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim convergence --fracture {input} --out {output} 2> {log}"


use rule spheres_convergence_figure as spheres_fracture_convergence_figure with:
    input:
        "results/3d/fracture_convergence.nc",
    output:
        png=report("results/3d/figures/fracture_convergence/{observable}.png",
                   caption="../report/spheres.rst", category="3D", subcategory="Fracture"),
        pdf="results/3d/figures/fracture_convergence/{observable}.pdf",
    log:
        "logs/3d/fracture_convergence_figure_{observable}.log",
    message:
        "3D fracture resolution ladder of {wildcards.observable}"
