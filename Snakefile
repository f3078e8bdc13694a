"""lemsim study pipeline: packing -> lattice -> runs -> study.nc -> figures."""

from snakemake.utils import min_version, validate

min_version("8.0")


configfile: "config/config.yaml"
configfile: "config/gravel.yaml"
configfile: "config/3d.yaml"
configfile: "config/ct.yaml"


validate(config, "workflow/schemas/config.schema.yaml")


report: "workflow/report/workflow.rst"


# Every wildcard's spelling, once for all rules: sample size and seed, nodes per diameter,
# rho_m ("max" or a number), loading, stiffness ratio, interface threshold, contact gap,
# critical distance, teeth, the paper's figure and a convergence observable.
wildcard_constraints:
    n=r"\d+",
    seed=r"\d+",
    nd=r"\d+",
    rho=r"max|[0-9.e+-]+",
    loading=r"tension|compression",
    kp=r"[0-9.e+-]+",
    pm=r"[0-9.e+-]+",
    gap=r"[0-9.e+-]+",
    cd=r"[0-9.e+-]+",
    teeth=r"[0-9]+",
    fig=r"fig[1-6]",
    observable=r"[a-z_]+",


include: "workflow/rules/common.smk"
include: "workflow/rules/packing.smk"
include: "workflow/rules/lattice.smk"
include: "workflow/rules/solve.smk"
include: "workflow/rules/dem.smk"
include: "workflow/rules/study.smk"
include: "workflow/rules/fracture.smk"
include: "workflow/rules/convergence.smk"
include: "workflow/rules/gravel.smk"
include: "workflow/rules/spheres.smk"
include: "workflow/rules/ct.smk"


rule all:
    default_target: True
    input:
        paper_outputs(),
        convergence_outputs(),
        gravel_outputs(),
        spheres_outputs(),
        dimensions_outputs(),
        fracture3d_outputs(),
        ct_outputs(),


rule paper:
    input:
        paper_outputs(),


rule convergence:
    input:
        convergence_outputs(),


rule gravel:
    input:
        gravel_outputs(),


rule spheres:
    input:
        spheres_outputs(),


rule fracture3d:
    input:
        fracture3d_outputs(),


rule ct:
    input:
        ct_outputs(),


rule dimensions:
    input:
        dimensions_outputs(),


rule packings:
    input:
        grid_files(PACKING, *STUDIES),


rule lattices:
    input:
        grid_files(LATTICE, *STUDIES),
        grid_files(PHASES, *STUDIES),


rule runs:
    input:
        grid_files(RUN, "stress", "dem"),


rule dem_comparison:
    input:
        grid_files(COMPARISON, "dem"),
        grid_files(FORCES, "dem"),


rule study:
    input:
        "results/study.nc",


rule fracture_study:
    input:
        fracture_outputs(),


rule figures:
    input:
        figure_files(),


rule fig1:
    input:
        "results/figures/fig1.png",
        "results/figures/fig1.pdf",


rule fig2:
    input:
        "results/figures/fig2.png",
        "results/figures/fig2.pdf",


rule fig3:
    input:
        "results/figures/fig3.png",
        "results/figures/fig3.pdf",


rule fig4:
    input:
        "results/figures/fig4.png",
        "results/figures/fig4.pdf",


rule fig5:
    input:
        "results/figures/fig5.png",
        "results/figures/fig5.pdf",


rule fig6:
    input:
        "results/figures/fig6.png",
        "results/figures/fig6.pdf",
