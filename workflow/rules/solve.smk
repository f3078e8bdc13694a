rule solve:
    input:
        "results/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc",
    output:
        "results/runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc",
    log:
        "logs/solve/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    benchmark:
        "results/benchmarks/solve/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.tsv"
    params:
        options=solve_options,
    # One thread per job: the results are then the same whatever -c is, and a grid of
    # independent solves uses the cores better than one threaded factorization.
    threads: 1
    resources:
        mem_mb=8000,
        runtime=30,
    message:
        "Solving lattice n{wildcards.n} s{wildcards.seed} nd{wildcards.nd} rho_m {wildcards.rho} in {wildcards.loading}, k_p/k_m = {wildcards.kp}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "MKL_NUM_THREADS={threads} OMP_NUM_THREADS={threads}"
        " lemsim solve {input} --loading {wildcards.loading} --kp-over-km {wildcards.kp}"
        " {params.options} --out {output} 2> {log}"
