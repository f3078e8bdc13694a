rule pack:
    output:
        "results/packings/n{n}_s{seed}.nc",
    log:
        "logs/pack/n{n}_s{seed}.log",
    benchmark:
        "results/benchmarks/pack/n{n}_s{seed}.tsv"
    wildcard_constraints:
        n=r"\d+",
        seed=r"\d+",
    params:
        diameter_ratio=config["packing"]["diameter_ratio"],
        pressure=config["packing"]["pressure"],
        contact_stiffness=config["packing"]["contact_stiffness"],
        friction=config["packing"]["friction"],
        force_tolerance=config["packing"]["force_tolerance"],
        max_steps=config["packing"]["max_steps"],
    threads: 1
    resources:
        mem_mb=1000,
        runtime=30,
    message:
        "Packing {wildcards.n} disks by DEM isotropic compression, seed {wildcards.seed}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim pack --n-particles {wildcards.n} --seed {wildcards.seed}"
        " --diameter-ratio {params.diameter_ratio} --pressure {params.pressure}"
        " --contact-stiffness {params.contact_stiffness} --friction {params.friction}"
        " --force-tolerance {params.force_tolerance} --max-steps {params.max_steps}"
        " --out {output} 2> {log}"
