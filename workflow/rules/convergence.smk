# The resolution-convergence study (config section convergence): the grid's own rules on
# their own paths, one tree per contact-zone gap contact_gap (results/convergence/g{gap}/).


CONV_LATTICE = "results/convergence/g{gap}/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc"
CONV_RUN = "results/convergence/g{gap}/runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
CONV_DEM = "results/convergence/g{gap}/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}.nc"


use rule discretize as convergence_discretize with:
    output:
        CONV_LATTICE,
    log:
        "logs/convergence/discretize/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}.log",
    benchmark:
        "results/benchmarks/convergence/discretize/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}.tsv"
    params:
        contact_gap=lambda wildcards: wildcards.gap,
    message:
        "Convergence: discretizing n{wildcards.n} s{wildcards.seed} at {wildcards.nd} nodes per diameter, rho_m {wildcards.rho}, contact_gap {wildcards.gap}"


use rule solve as convergence_solve with:
    input:
        CONV_LATTICE,
    output:
        CONV_RUN,
    log:
        "logs/convergence/solve/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    benchmark:
        "results/benchmarks/convergence/solve/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.tsv"
    message:
        "Convergence: solving n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} contact_gap {wildcards.gap}, {wildcards.loading}, k_p/k_m {wildcards.kp}"


use rule summarize as convergence_summarize with:
    input:
        CONV_RUN,
    output:
        "results/convergence/g{gap}/summaries/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc",
    log:
        "logs/convergence/summarize/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    message:
        "Convergence: summarizing n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} contact_gap {wildcards.gap} {wildcards.loading} k_p/k_m {wildcards.kp}"


use rule fracture as convergence_fracture with:
    input:
        CONV_LATTICE,
    output:
        "results/convergence/g{gap}/fracture/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm}_l{cd}_t{teeth}.nc",
    log:
        "logs/convergence/fracture/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}_pm{pm}_l{cd}_t{teeth}.log",
    benchmark:
        "results/benchmarks/convergence/fracture/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}_pm{pm}_l{cd}_t{teeth}.tsv"
    params:
        options=convergence_fracture_options,
    message:
        "Convergence: fracture of n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} contact_gap {wildcards.gap}, {wildcards.loading}, interface {wildcards.pm}, critical distance {wildcards.cd}, teeth {wildcards.teeth}"


use rule dem as convergence_dem with:
    input:
        packing="results/packings/n{n}_s{seed}.nc",
        lattice=CONV_LATTICE,
    output:
        CONV_DEM,
    log:
        "logs/convergence/dem/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}.log",
    benchmark:
        "results/benchmarks/convergence/dem/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}.tsv"
    message:
        "Convergence: cohesive DEM on n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} contact_gap {wildcards.gap}, {wildcards.loading}"


use rule compare_forces as convergence_compare_forces with:
    input:
        run=CONV_RUN,
        dem=CONV_DEM,
    output:
        "results/convergence/g{gap}/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_comparison.nc",
    log:
        "logs/convergence/compare_forces/g{gap}_n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    message:
        "Convergence: lattice against DEM forces, n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} contact_gap {wildcards.gap} {wildcards.loading}"


rule convergence_table:
    input:
        summaries=convergence_files("stress"),
        fracture=convergence_files("fracture"),
        comparisons=convergence_files("dem"),
    output:
        "results/convergence.nc",
    log:
        "logs/convergence/convergence.log",
    resources:
        mem_mb=4000,
        runtime=10,
    message:
        "Collecting the convergence study into results/convergence.nc"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim convergence --summaries {input.summaries} --fracture {input.fracture}"
        " --comparison {input.comparisons} --out {output} 2> {log}"


rule convergence_figure:
    input:
        "results/convergence.nc",
    output:
        png=report(
            "results/figures/convergence/{observable}.png",
            caption="../report/convergence.rst",
            category="Convergence",
        ),
        pdf="results/figures/convergence/{observable}.pdf",
    log:
        "logs/convergence/figure_{observable}.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Convergence figure of {wildcards.observable}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure convergence {input} --observable {wildcards.observable}"
        " --out {output.png} {output.pdf} 2> {log}"
