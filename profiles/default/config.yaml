# Used automatically by `snakemake` in this folder (workflow profile).
cores: 2
printshellcmds: true
rerun-incomplete: true
show-failed-logs: true
