# Run the grid on a SLURM cluster: `snakemake --profile workflow/profiles/slurm`.
# Needs the executor plugin: `pip install snakemake-executor-plugin-slurm`.
# Execution settings only (never science); each rule's threads, mem_mb and runtime
# (minutes) come from the rules, and are the requests sent to SLURM.
executor: slurm
jobs: 100
latency-wait: 60
printshellcmds: true
rerun-incomplete: true
# A failed job is not resubmitted: lemsim's failures are deterministic (a corrupt input, a
# lattice too large for the job's memory), so a retry would fail the same way. After a
# preemption or a node failure, run the same command again: it resumes where it stopped.
retries: 0
# Job groups: one SLURM job per lattice runs it and everything made from it (its solves,
# fracture runs, DEM twin, summaries and per-run figures), and one job makes the studies
# and their figures. The executor runs a group's jobs one after another, so a group asks
# for one core (cores), the largest memory of its jobs and the sum of their runtimes.
cores: 1
groups:
  - discretize=lattice
  - phases_figure=lattice
  - solve=lattice
  - summarize=lattice
  - dem=lattice
  - compare_forces=lattice
  - force_figure=lattice
  - fracture=lattice
  - crack_figure=lattice
  - convergence_discretize=lattice
  - convergence_solve=lattice
  - convergence_summarize=lattice
  - convergence_fracture=lattice
  - convergence_dem=lattice
  - convergence_compare_forces=lattice
  - gravel_segmentation_figure=lattice
  - gravel_discretize=lattice
  - gravel_solve=lattice
  - gravel_summarize=lattice
  - gravel_stress_figure=study
  - gravel_grains_figure=lattice
  - gravel_fracture_discretize=lattice
  - gravel_fracture=lattice
  - gravel_crack_figure=lattice
  - aggregate=study
  - figure=study
  - grain_stress_figure=study
  - fracture_summary=study
  - strength_figure=study
  - response_figure=study
  - convergence_table=study
  - convergence_figure=study
  - gravel_aggregate=study
  - gravel_pdfs_figure=study
group-components:
  - study=100
default-resources:
  slurm_partition: ""      # set your partition, or leave empty for the cluster default
  slurm_account: ""        # set your account if the cluster needs one
  mem_mb: 2000
  runtime: 30
