# The study: the embedded world and models, sized so the tables can tell the methods apart.
# An overlay of config.yaml (what differs); its sizes were fixed from what it must resolve,
# before any of its results were seen:
#   snakemake --cores 2 study --configfile configs/study.yaml
# (the target `study`: results/study/{r2r_table,r4r_table,ablation_replace,fid_table}.csv)
# The rest comes from config.yaml (192 px skybox faces, 4 denoising steps). The run in
# benchmarks/RESULTS.md (code 0f68064): 2 h 4 min on 2 cores from a clean clone.
results_dir: results/study
work_dir: work/study
data_dir: data/study_world

world:
  # val_unseen: 12 held-out houses x 15 paths x 3 instructions = 540 episodes. An SR difference
  # between two agents is a mean of per-episode differences in {-1, 0, +1}; at ~40 % SR and the
  # agents disagreeing on ~40 % of episodes its sd is ~0.63, so 540 episodes x 3 seeds give a 95 %
  # half-width of 1.96 * 63 / sqrt(1620) = 3.1 points from the episodes, leaving room within the
  # +-5 goal for a seed-to-seed sd of the difference of up to ~3.4 points.
  houses: {train: 8, val_unseen: 12, test: 2}
  episodes: {train: 24, val_seen: 4, val_unseen: 15, test: 10}
  r4r: {max_paths: 60}    # R4R: 60 joined paths x 9 instruction pairs = 540 episodes per split, as R2R

adapt:                    # long enough to move what the models draw (the default's 150 steps at 1e-4 do not)
  steps: 1200
  lr: 3.0e-4
  checkpoint_every: 200

generate:
  max_per_scan: null      # every viewpoint of every training house: the replaced share of observations is p

experiments:
  seeds: [0, 1, 2]

agent:
  pretrain: {iterations: 600}                   # the schedule the default ran before it became a 15-minute demo
  # fine-tuning: 120 iterations of 16 episodes (3.3 passes over R2R's 576 training instructions) at the
  # default's lr, validated every 40 (0, 40, 80, 120). Fixed for its cost before the run: with DUET's SAP
  # pre-training (benchmarks/RESULTS.md, A6, DUET seed 0) val_unseen SR was flat from iteration 40
  # (46.9 / 45.2 / 46.9 at 40 / 100 / 160); 160 iterations every 20 would take the study past 2 hours.
  finetune: {iterations: 120, eval_every: 40}
