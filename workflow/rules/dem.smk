rule dem:
    input:
        packing="results/packings/n{n}_s{seed}.nc",
        lattice="results/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc",
    output:
        "results/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}.nc",
    log:
        "logs/dem/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}.log",
    benchmark:
        "results/benchmarks/dem/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}.tsv"
    params:
        options=dem_options,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    message:
        "Cohesive DEM on lattice n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} in {wildcards.loading}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim dem {input.packing} --lattice {input.lattice} --loading {wildcards.loading}"
        " {params.options} --out {output} 2> {log}"


rule compare_forces:
    input:
        run="results/runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc",
        dem="results/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}.nc",
    output:
        "results/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_comparison.nc",
    log:
        "logs/compare_forces/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Lattice against DEM forces, n{wildcards.n} s{wildcards.seed} {wildcards.loading} k_p/k_m {wildcards.kp}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim compare {input.run} {input.dem} --out {output} 2> {log}"


rule force_figure:
    input:
        "results/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_comparison.nc",
    output:
        "results/figures/forces/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.png",
    log:
        "logs/force_figure/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Force-comparison figure (paper Fig. 6 style), {wildcards.loading} k_p/k_m {wildcards.kp}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure forces {input} --out {output} 2> {log}"
