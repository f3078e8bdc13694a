rule discretize:
    input:
        "results/packings/n{n}_s{seed}.nc",
    output:
        "results/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc",
    log:
        "logs/discretize/n{n}_s{seed}_nd{nd}_rho_m{rho}.log",
    benchmark:
        "results/benchmarks/discretize/n{n}_s{seed}_nd{nd}_rho_m{rho}.tsv"
    params:
        contact_gap=config["lattice"].get("contact_gap", 0.0),
    threads: 2
    resources:
        mem_mb=4000,
        runtime=10,
    message:
        "Discretizing packing n{wildcards.n} s{wildcards.seed} at {wildcards.nd} nodes per diameter, rho_m = {wildcards.rho}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim discretize {input} --nodes-per-diameter {wildcards.nd}"
        " --rho-m {wildcards.rho} --contact-gap {params.contact_gap} --out {output} 2> {log}"


rule phases_figure:
    input:
        "results/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc",
    output:
        "results/figures/phases/n{n}_s{seed}/nd{nd}_rho_m{rho}.png",
    log:
        "logs/phases_figure/n{n}_s{seed}_nd{nd}_rho_m{rho}.log",
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Quick-look phase map of lattice n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure phases {input} --out {output} 2> {log}"
