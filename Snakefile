"""lemsim study pipeline: packing -> lattice -> runs -> study.nc -> figures."""

from snakemake.utils import min_version, validate

min_version("8.0")


configfile: "config/config.yaml"
configfile: "config/gravel.yaml"


validate(config, "workflow/schemas/config.schema.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/packing.smk"
include: "workflow/rules/lattice.smk"
include: "workflow/rules/solve.smk"
include: "workflow/rules/dem.smk"
include: "workflow/rules/study.smk"
include: "workflow/rules/fracture.smk"
include: "workflow/rules/convergence.smk"
include: "workflow/rules/gravel.smk"


rule all:
    default_target: True
    input:
        paper_outputs(),
        convergence_outputs(),
        gravel_outputs(),


rule paper:
    input:
        paper_outputs(),


rule convergence:
    input:
        convergence_outputs(),


rule gravel:
    input:
        gravel_outputs(),


rule packings:
    input:
        packing_files(),


rule lattices:
    input:
        lattice_files(),
        lattice_files("results/figures/phases/n{n}_s{seed}/nd{nd}_rho_m{rho}.png"),


rule runs:
    input:
        run_files(),


rule dem_comparison:
    input:
        dem_files("results/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_comparison.nc"),
        dem_files("results/figures/forces/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.png"),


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
