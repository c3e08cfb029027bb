"""The VLN agent: DUET with PanoGen++'s generated environments (paper Section 3.4, Algorithm 2).

Modules (each readable in one sitting): env (graph navigation without the simulator, candidates,
feature replacement, the pseudo interactive demonstrator), text (tokenizers), model (DUET),
walk (the agent loop), training (resumable optimisation), pretrain (MLM/MRM/SAP), finetune
(SAP + PID, validation, prediction).

Public API (the workflow calls exactly these):

build_tokenizer(instructions, cfg, out_dir) -> None
    Train the embedded default's WordPiece vocabulary (cfg["tokenizer"]: vocab_size, min_frequency, max_length)
    on the training instructions; writes a BertTokenizerFast folder.
load_tokenizer(name_or_dir, max_length)
    A transformers tokenizer from a folder or a model id (e.g. bert-base-uncased).
pretrain(cfg, *, connectivity_dir, annotations, features, generated, tokenizer_dir, out_dir, seed, objects=None) -> dict
    features: {"original": h5 path, name: h5 path, ...}; generated: the names used for
    replacement (may be empty); objects: REVERIE's object feature files keyed as features
    (panogenpp.features.objects), which give the agent object tokens and the OG task.  Writes out_dir/model.pt
    (a state_dict, torch.load(...,
    weights_only=True)), out_dir/loss.csv, out_dir/ckpt/last.pt.  Resumes from the checkpoint.
finetune(cfg, *, connectivity_dir, train_annotations, val_annotations, features, generated,
         replace_prob, tokenizer_dir, init, out_dir, seed, select="SR", objects=None) -> dict
    val_annotations: {split: path}; init: a pretrain model.pt or None.  Writes out_dir/best.pt
    (best val_unseen SR, the later on a tie, as DUET's >=), out_dir/log.csv (iteration, losses, sr_{split}),
    out_dir/ckpt/last.pt.  Returns {"best_iteration", "best_sr", "val": {sr_split: SR}}.
predict(cfg, *, checkpoint, connectivity_dir, annotations, features_path,
        tokenizer_dir, objects_path=None) -> list[dict]
    Greedy predictions in the leaderboard format [{instr_id, trajectory: [[vp, heading, elevation]]}]
    (and pred_objid with objects_path);
    score them with panogenpp.eval.score_predictions / write them with write_submission.

cfg is the `agent:` config section, or the part of it one step reads (panogenpp.config.AGENT_KEYS, what
the rules pass; every key of it present): threads, device
(cpu | cuda), tokenizer (vocab_size, min_frequency, max_length), model (hidden, heads, ffn, text_layers, pano_layers,
cross_layers, dropout, max_text,
max_steps, bert_init, lxmert_init), pretrain (iterations, batch_size, lr, lr_schedule, warmup, weight_decay, grad_clip,
betas, tasks {mlm, mrm, sap, og} (ratios; one task per batch; og only with objects), sap_samples
{full, prefix, off_path} (ratios), sap_off_path and mrm_whole_path {r2r, reverie}, extra_instructions (R2R's;
agent/extra.py), generated_prob, replace_candidates, checkpoint_every, stop_after), finetune (iterations, batch_size,
lr, lr_schedule, warmup, weight_decay, grad_clip, betas, lambda_tf, lambda_sample, feat_dropout, max_steps,
eval_every (validation and checkpoint), eval_batch_size, keep_per_episode, replace_candidates, stop_after).
`stop_after: N` ends a run after N iterations at a checkpoint, as a kill or a cluster time limit would; rerunning
resumes it.
"""

from .finetune import finetune, predict
from .pretrain import pretrain
from .text import build_tokenizer, load_tokenizer

__all__ = ["build_tokenizer", "load_tokenizer", "pretrain", "finetune", "predict"]
