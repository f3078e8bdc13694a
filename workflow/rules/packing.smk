rule pack:
    output:
        "results/packings/n{n}_s{seed}.nc",
    log:
        "logs/pack/n{n}_s{seed}.log",
    benchmark:
        "results/benchmarks/pack/n{n}_s{seed}.tsv"
    params:
        options=pack_options,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=30,
    message:
        "Packing {wildcards.n} disks by DEM isotropic compression, seed {wildcards.seed}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim pack --n-particles {wildcards.n} --seed {wildcards.seed} {params.options}"
        " --out {output} 2> {log}"
