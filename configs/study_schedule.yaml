# The study's fine-tuning schedule, fixed on the DUET row alone before any other row runs (issue 44):
#   snakemake --cores 2 schedule --configfile configs/study.yaml configs/study_schedule.yaml
#   python benchmarks/study_schedule.py work/study/agent/R2R/none
# An overlay of configs/study.yaml: DUET's three seeds fine-tuned far past the study's schedule and validated on
# val_unseen every 40 iterations. The rule that picks the study's agent.finetune.iterations from these curves was
# written before they were run (benchmarks/study_schedule.py): the first validation T at which the mean over seeds
# of val_unseen SR, at T and at the validation before it, is within 1 point of the curve's maximum. The study shares
# this run's work folder, so its world, features and pre-trained DUET agents are reused; the fine-tunings rerun
# (their iterations change) and this run's curves are kept under results/study_schedule.
results_dir: results/study_schedule
agent:
  finetune: {iterations: 800, eval_every: 40, val_splits: [val_unseen]}
