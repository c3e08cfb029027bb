# A follow-up of the study's v2 run (docs/study.md, "Against the paper's claims"): its agents train
# without DUET's regularisers, and views that do not match their place may stand in for them. This
# overlay of configs/study.yaml gives the agents DUET's own values (configs/real.yaml): dropout 0.1
# in the model (pre-training and fine-tuning) and feature dropout 0.4 in fine-tuning. Run on the
# study's finished folder, for the DUET and shuffled rows only (the other rows would rerun too:
# every agent job reads these keys), with the study's sizes (3 seeds, 540 val_unseen episodes,
# 680 fine-tuning iterations), in a copy of that folder so the study's agents are kept:
#   snakemake --cores 2 --configfile configs/study.yaml configs/study_dropout.yaml -- \
#     results/study/agent/R2R/{none,shuffled-p50}/seed{0,1,2}/episodes.csv
agent:
  model: {dropout: 0.1}
  finetune: {feat_dropout: 0.4}
