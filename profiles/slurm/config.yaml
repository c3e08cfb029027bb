# Slurm cluster profile (snakemake-executor-plugin-slurm, pinned in pyproject.toml):
#   snakemake --profile profiles/slurm --cores 256 --configfile configs/real.yaml all_generated
# profiles/default (the workflow profile: rerun-incomplete, ..., cores: 2) still applies on top of
# this one; --cores caps every job's threads, hence the larger value on the command line.
# Account and partition are the site's: add `slurm_account: ...` and `slurm_partition: ...` to
# default-resources below, or pass --slurm-no-account where the site has no accounts; --slurm-status-command squeue
# where sacct has no accounting database behind it.
executor: slurm
jobs: 100                      # submitted at once
latency-wait: 60               # shared file systems show a job's outputs late
max-status-checks-per-second: 1

# Sizes for configs/real.yaml (640x480 views, BLIP-2 FlanT5-xxl, SD 2.1 at 512x512, one 80 GB GPU); the
# rehearsal's measured host memory and CPU times beside them: benchmarks/RESULTS.md, "The rehearsal".
# runtime in minutes. Threads (--cpus-per-task) come from the config (diffusion.threads, ...).
# GPUs: the GPU rules ask for `gpu: 1` themselves when their device in the config is cuda; the
# plugin turns that into `--gpus=1` (use `gpu_model` or `gres` in set-resources for a GPU type).
default-resources:
  mem_mb: 4000
  runtime: 60
set-resources:
  views: {mem_mb: 2000, runtime: 60}          # rehearsal: 0.64 GB a scan; ~25 min a group of 10 scans (RESULTS.md)
  panoramas: {mem_mb: 8000, runtime: 60}
  captions: {mem_mb: 64000, runtime: 240}     # BLIP-2 FlanT5-xxl in bf16: ~25 GB of weights
  adapt: {mem_mb: 64000, runtime: 720}        # 40,000 steps; a job that runs out of time resumes from its checkpoint
  generate: {mem_mb: 48000, runtime: 720}     # one (set, scan): up to ~130 panoramas of 36 views
  features: {mem_mb: 16000, runtime: 240}     # CLIP ViT-B/16 over one set's views (original: ~380k); resumes by scan
  fid_table: {mem_mb: 32000, runtime: 240}
  agent_pretrain: {mem_mb: 32000, runtime: 1440}
  agent_finetune: {mem_mb: 32000, runtime: 1440}

# Per-scan CPU jobs are small: several go in one submission. A group holds only jobs of one rule,
# which never depend on each other, so merged components cannot wait on themselves.
groups:
  views: views
  panoramas: panoramas
group-components:
  views: 10
  panoramas: 20
