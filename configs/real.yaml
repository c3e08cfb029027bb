# A real run: Matterport3D, BLIP-2 FlanT5-xxl, Stable Diffusion 2.1 and its inpainting model, GPUs.
# An overlay of config.yaml holding what differs: the paper's settings (PanoGen++, Section 4.1).
#   snakemake --cores 8 --configfile configs/real.yaml all_generated               (one GPU machine)
#   snakemake --profile profiles/slurm --configfile configs/real.yaml all_generated (a Slurm cluster)
# data_dir holds the Matterport3D simulator layout:
#   connectivity/{scan}_connectivity.json and scans.txt  (Matterport3DSimulator's connectivity/)
#   v1/scans/{scan}/matterport_skybox_images/            (the skybox images of the Matterport3D download)
#   annotations/R2R_{train,val_seen,val_unseen,test}.json (R2R; splits are read from them)
#   annotations/R4R_{train,val_seen,val_unseen}.json    (google-research's R4R generator run on R2R)
#   annotations/NDH_{train,val_seen,val_unseen,test}.json (CVDN's tasks/NDH/data/{split}.json, renamed)
#   annotations/REVERIE_{split}.json and BBoxes.json     (REVERIE's tasks/REVERIE/data/ files)
data_dir: data/mp3d
results_dir: results/real
work_dir: work/real
world: null               # no procedural world: the scans are read from data_dir

views: {width: 640, height: 480, format: jpg}   # R2R's discretisation: 640x480 at 60 degrees
panoramas: {width: 2048, height: 1024}

captions:                 # the R2R training environments (7,705 panoramas)
  backend: blip2
  model: Salesforce/blip2-flan-t5-xxl     # or a local folder with the downloaded model
  batch_size: 32
  dtype: bfloat16
  device: cuda

diffusion:
  text2img: stabilityai/stable-diffusion-2-1-base
  inpaint: stabilityai/stable-diffusion-2-inpainting
  device: cuda
  dtype: bfloat16
  threads: 4              # data loading beside the GPU

adapt:                    # the paper: rank 64, constant lr 1e-7, batch 8, 40,000 iterations
  rank: 64
  alpha: 64
  lr: 1.0e-7
  steps: 40000
  resolution: [512, 512]  # SD 2.1-base's resolution; views are resized to it
  mixed_precision: bf16
  gradient_checkpointing: true
  noise_offset: 0.0       # SD 2.1 was pre-trained without offset noise
  checkpoint_every: 1000  # (mask_strategy [PRM, HIM]: not stated in the paper; the adapter serves both settings)

generate:
  max_per_scan: null      # every training viewpoint
  job_per: scan           # one job per (set, scan): the cluster's unit (profiles/slurm)
  steps: 50
  guidance_scale: 7.5
  frame: [512, 512]       # SD 2.1-base's and the adapters' frame (adapt.resolution); PRM keeps its 128 x 128 centre
  sets:                   # PanoGen outpainted with SD 1.5's inpainting model (runwayml/stable-diffusion-inpainting,
    panogen:              # now published under this id), or a local folder of it
      models: {inpaint: stable-diffusion-v1-5/stable-diffusion-inpainting}

features:
  encoder: openai/clip-vit-base-patch16   # 512-d projected embeddings (PanoGen's file: 512 + 1000)
  logits: imagenet        # DUET's masked region modelling targets: 1,000 ImageNet logits
  logits_model: google/vit-base-patch16-224   # or a local folder of an ImageNet ViT-B/16 classifier
  batch_size: 128
  device: cuda

quality: {n_views: 10000, fid_bootstrap: 10}   # views sampled per set, as the paper

experiments:
  seeds: [0, 1, 2]
  ablations:
    max_panoramas: [1000, 2500, 4500, 6500]   # Table 5 (paper: 1000, 2500, 4500, 6500, 7705)
    rank: [8, 16, 32, 128]                    # Figure 6 (paper's best: 64)

agent:                    # DUET's sizes, the paper's schedules
  threads: 4
  device: cuda
  tokenizer: {name: bert-base-uncased, vocab_size: 30522, max_length: 200}
  model: {hidden: 768, heads: 12, ffn: 3072, text_layers: 9, pano_layers: 2, cross_layers: 4, dropout: 0.1,  # bert-base's
          max_text: 200, bert_init: null, lxmert_init: unc-nlp/lxmert-base-uncased}   # DUET's init_pretrained: lxmert
  pretrain: {iterations: 100000, batch_size: 64, lr: 5.0e-5, tasks: {mlm: 1, mrm: 1, sap: 1, og: 1}, checkpoint_every: 2500,
             lr_schedule: linear, warmup: 10000, weight_decay: 0.01, betas: [0.9, 0.98], grad_clip: 5.0,   # r2r_pretrain.json
             # DUET's R2R pre-training reads PREVALENT's augmented instructions beside R2R_train (r2r_pretrain.json):
             # put DUET's R2R_prevalent_aug_train_enc.jsonl (bert-base-uncased ids) here
             extra_instructions: [data/mp3d/pretrain/R2R_prevalent_aug_train_enc.jsonl]}
  # DUET's fine-tuning (scripts/run_r2r.sh, agent_base.py): torch AdamW's defaults (its --decay is never passed to
  # the optimiser), the gradient clipped at 40, --feat_dropout 0.4; its --dropout 0.5 reaches only the Critic, unused
  # by dagger training: the model keeps model.dropout 0.1
  finetune: {iterations: 40000, batch_size: 8, lr: 1.0e-5, max_steps: 15, eval_every: 1000,
             betas: [0.9, 0.999], weight_decay: 0.01, grad_clip: 40.0, feat_dropout: 0.4}
