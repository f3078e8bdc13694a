# Run the grid on a SLURM cluster: `snakemake --profile workflow/profiles/slurm`.
# Needs the executor plugin: `pip install snakemake-executor-plugin-slurm`.
# Execution settings only (never science); each rule's threads, mem_mb and runtime
# (minutes) come from the rules, and are the requests sent to SLURM.
executor: slurm
jobs: 100
latency-wait: 60
printshellcmds: true
rerun-incomplete: true
retries: 1
default-resources:
  slurm_partition: ""      # set your partition, or leave empty for the cluster default
  slurm_account: ""        # set your account if the cluster needs one
  mem_mb: 2000
  runtime: 30
