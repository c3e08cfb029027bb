# The tiny world and schedules of the end-to-end tests: an overlay of config.yaml (what differs).
#   snakemake --cores 2 world --configfile configs/test.yaml
seed: 7
data_dir: data/test_world
results_dir: results/test
work_dir: work/test

world:                    # three houses, small skyboxes
  houses: {train: 1, val_unseen: 1, test: 1}
  two_floor_prob: 0.5
  families: {all: [warm, modern]}   # the default's house protocol, two of its looks
  skybox: {size: 64, jpeg_quality: 90}
  episodes: {train: 6, val_seen: 2, val_unseen: 4, test: 4}
  r4r: {max_paths: 40}

views: {width: 64, height: 48}
panoramas: {width: 128, height: 64}
captions: {max_new_tokens: 20}

adapt: {batch_size: 2, steps: 6, resolution: [64, 48], noise_offset: 0.0, mask_strategy: PRM, checkpoint_every: 3}

generate:
  job_per: scan           # one job per (set, scan): the unit the resume and Slurm tests kill and compare
  max_per_scan: 2         # two panoramas a scan: test_resume kills a job between them
  steps: 2
  group_size: 2

features: {batch_size: 36}
quality: {kid_subsets: 10, kid_subset_size: 100, fid_bootstrap: 5}

experiments:
  seeds: [0]
  ablations: {max_panoramas: [1], rank: [4]}

agent:
  pretrain: {iterations: 20, checkpoint_every: 10}
  finetune: {iterations: 4, eval_every: 2}
