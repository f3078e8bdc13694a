# Execution settings only (never science): used automatically by `snakemake`.
cores: 2
printshellcmds: true
rerun-incomplete: true
