# Snakemake profile: every job of the workflow as a SLURM batch job
# (snakemake-executor-plugin-slurm, pinned in workflow/envs/requirements.txt).
#   .venv/bin/snakemake --profile profiles/slurm --configfile my.yaml
# Each job asks SLURM for what its rule declares: threads -> --cpus-per-task,
# mem_mb -> --mem, runtime (minutes) -> --time. See profiles/README.md.
executor: slurm
# SLURM jobs in flight at once.
jobs: 20
# The sum of threads of the jobs in flight; also the `threads` of the rules
# that take `workflow.cores` unless set-threads below says otherwise.
cores: 256
set-threads:
  sfm: 16
  extract_query_features: 8
# Outputs appear on the shared file system some time after the job ends.
latency-wait: 60
keep-going: true
rerun-incomplete: true
printshellcmds: true
# A job killed by the node (out of memory, time limit) is tried once more.
retries: 1
# Site specific: uncomment and set.
# default-resources:
#   slurm_partition: batch
#   slurm_account: my_group
# slurm-no-account: true          # clusters without accounts
# slurm-status-command: squeue    # clusters without an accounting database (sacct)
