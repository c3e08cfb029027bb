# The study: the embedded world and models, sized so the tables can tell the methods apart.
# An overlay of config.yaml (what differs); its sizes were fixed from what it must resolve,
# before any of its results were seen:
#   snakemake --cores 2 study --configfile configs/study.yaml
# (the target `study`: experiments.study_tables below, results/study/{r2r_table,ablation_replace,fid_table}.csv)
# The rest comes from config.yaml (192 px skybox faces, 4 denoising steps; world.split house). The run in
# benchmarks/RESULTS.md: see its "The study" section (time, code, machine).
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
  extra_rows: [restyled, shuffled]   # the controls bracket the methods' effect (issue 44): rows of Tables 1, 2, 6
  # the budget (2 h 30 min on 2 cores) at the schedule below, estimated from the agent's cost per iteration
  # (RESULTS "Agent iteration cost") before the run: about 4 h 30 min on the 2 cores with R4R and Table 3's five
  # ratios, 2 h 50 min without them. Dropped in the issue's order: R4R (the random walk beats every agent on SR in this
  # world), then Table 3's p = 0.1 and 0.7. It still does not fit; it runs in resumable pieces (docs/study.md).
  study_tables: [r2r_table, ablation_replace, fid_table]
  ablations: {replace_prob: [0.0, 0.3, 0.5]}

agent:
  pretrain: {iterations: 600}                   # the schedule the default ran before it became a 15-minute demo
  # fine-tuning: fixed on the DUET row alone before any other row ran (configs/study_schedule.yaml): DUET's three
  # seeds fine-tuned 800 iterations of 16 episodes, validated on val_unseen every 40; the mean over seeds first had
  # two validations within 1 point of its maximum (49.8) at 680 (640: 49.2; 0: 39.3, 120: 40.5, 400: 47.4)
  # (benchmarks/study_schedule.py; RESULTS "The study"). val_seen is scored at the end by agent_eval.
  finetune: {iterations: 680, eval_every: 40, val_splits: [val_unseen]}
