rule summarize:
    input:
        "results/runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc",
    output:
        "results/summaries/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc",
    log:
        "logs/summarize/n{n}_s{seed}_nd{nd}_rho_m{rho}_{loading}_kp{kp}.log",
    params:
        bins=sigma_bins_option,
    resources:
        mem_mb=2000,
        runtime=5,
    message:
        "Summarizing run n{wildcards.n} s{wildcards.seed} rho_m {wildcards.rho} {wildcards.loading} k_p/k_m {wildcards.kp}"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim summarize {input} --sigma-yy-bins {params.bins} --out {output} 2> {log}"


rule aggregate:
    input:
        summaries=grid_files(SUMMARY, "stress"),
        comparisons=grid_files(COMPARISON, "dem"),
    output:
        "results/study.nc",
    log:
        "logs/aggregate/study.log",
    benchmark:
        "results/benchmarks/aggregate/study.tsv"
    resources:
        mem_mb=4000,
        runtime=10,
    message:
        "Aggregating the run summaries and force comparisons into results/study.nc"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim aggregate {input.summaries} --comparison {input.comparisons}"
        " --out {output} 2> {log}"


rule figure:
    input:
        study="results/study.nc",
        run=map_run(),
    output:
        png=report(
            "results/figures/{fig}.png",
            caption="../report/figure.rst",
            category="Figures",
        ),
        pdf="results/figures/{fig}.pdf",
    log:
        "logs/figure/{fig}.log",
    resources:
        mem_mb=4000,
        runtime=5,
    message:
        "Drawing {wildcards.fig} of the paper"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure {wildcards.fig} {input.study} --run {input.run}"
        " --out {output.png} {output.pdf} 2> {log}"


rule grain_stress_figure:
    input:
        map_run(),
    output:
        png=report(
            "results/figures/grains.png",
            caption="../report/grains.rst",
            category="Figures",
        ),
        pdf="results/figures/grains.pdf",
    log:
        "logs/figure/grains.log",
    resources:
        mem_mb=4000,
        runtime=5,
    message:
        "Drawing the grain-stress map of the map run"
    conda:
        "../envs/lemsim.yaml"
    shell:
        "lemsim figure grains {input} --out {output.png} {output.pdf} 2> {log}"
