# A real run: Matterport3D, BLIP-2 FlanT5-xxl, Stable Diffusion 2.1 and its inpainting model, GPUs.
# The paper's settings (PanoGen++, Section 4.1) are the defaults here.
#   snakemake --cores 8 --configfile configs/real.yaml all_generated               (one GPU machine)
#   snakemake --profile profiles/slurm --configfile configs/real.yaml all_generated (a Slurm cluster)
# data_dir holds the Matterport3D simulator layout:
#   connectivity/{scan}_connectivity.json and scans.txt  (Matterport3DSimulator's connectivity/)
#   v1/scans/{scan}/matterport_skybox_images/            (the skybox images of the Matterport3D download)
#   annotations/R2R_{train,val_seen,val_unseen,test}.json (R2R; splits are read from them)
seed: 0
data_dir: data/mp3d
results_dir: results/real
work_dir: work/real

views:                    # R2R's discretisation: 640x480 at 60 degrees
  source: skybox
  width: 640
  height: 480
  vfov: 60
  format: jpg

panoramas: {width: 2048, height: 1024}

captions:
  backend: blip2
  model: Salesforce/blip2-flan-t5-xxl     # or a local folder with the downloaded model
  prompt: "a photo of"
  batch_size: 32
  dtype: bfloat16
  device: cuda
  max_new_tokens: 30
  splits: [train]         # captions of the R2R training environments (7,705 panoramas)

diffusion:
  text2img: stabilityai/stable-diffusion-2-1-base
  inpaint: stabilityai/stable-diffusion-2-inpainting
  device: cuda
  dtype: bfloat16
  attention: sdpa
  vae_slicing: true       # memory: 36 views of 512x512 through the VAE decoder at once
  threads: 4  # data loading beside the GPU

adapt:                    # the paper: rank 64, constant lr 1e-7, batch 8, 40,000 iterations
  rank: 64
  alpha: 64
  dropout: 0.0
  text_encoder: true
  lr: 1.0e-7
  weight_decay: 0.0
  batch_size: 8
  grad_accum: 1
  steps: 40000
  resolution: [512, 512]  # SD 2.1-base's resolution; views are resized to it
  mixed_precision: bf16
  gradient_checkpointing: true
  min_snr_gamma: null
  noise_offset: 0.0       # SD 2.1 was pre-trained without offset noise
  mask_strategy: [PRM, HIM]  # not stated in the paper; the adapter serves both settings (config.yaml)
  checkpoint_every: 1000
  max_panoramas: null     # Table 5 sweeps 1,000 to 7,705

generate:
  splits: [train]
  max_per_scan: null
  job_per: scan           # one job per (set, scan): the cluster's unit (profiles/slurm)
  steps: 50
  guidance_scale: 7.5
  batch_size: 16
  group_size: 4
  keep: 0.5
  loop_closure: true
  paste_back: true
  mask_strategy: PRM      # centre crop 128x128 on a 512x512 view
  sets:
    panogen: {setting: outpaint, adapters: false, label: "PanoGen"}
    inpaint: {setting: inpaint, adapters: true, label: "PanoGen++ inpainting"}
    outpaint: {setting: outpaint, adapters: true, label: "PanoGen++ outpainting"}

# ---- features and quality (issue 6): rules/features.smk, rules/quality.smk
features:                 # view features for the agent: {work}/features/{set}.hdf5, DUET's layout
  encoder: openai/clip-vit-base-patch16   # 512-d projected embeddings (PanoGen's file: 512 + 1000)
  pre_projection: false   # true: the vision tower's pooled features (768-d on ViT-B/16), not the projection
  crops: 1                # 1: CLIP's centre crop of each view | 3: mean over left/centre/right crops (whole view, 3x)
  logits: imagenet        # DUET's masked region modelling targets: 1,000 ImageNet logits
  logits_model: google/vit-base-patch16-224   # or a local folder of an ImageNet ViT-B/16 classifier
  prompt: "a photo of"    # zero-shot class prompts: "a photo of a kitchen"
  batch_size: 128
  device: cuda
  dtype: float32          # float32 | bfloat16 | float16

quality:                  # Table 6: {results}/fid_table.csv, generated sets against the original views
  n_views: 10000          # views sampled per set, as the paper
  extractor: auto         # auto (inception when inception_weights exists, else encoder) | inception | encoder
  inception_weights: null # pytorch-fid's pt_inception-2015-12-05-6726825d.pth to use Inception-v3 (needs pytorch-fid)
  kid_subsets: 100        # KID: mean of the unbiased MMD^2 over random subsets
  kid_subset_size: 1000   # (capped at the smaller set's size)
  fid_bootstrap: 10       # FID_std: bootstrap resamples of the panoramas (each an FID; 0: none)

experiments:              # the result tables (panogenpp/experiments.py; rules/agent.smk)
  seeds: [0, 1, 2]           # agent seeds; the tables show mean ± std over them
  replace_prob: 0.5       # p: each visited viewpoint's features replaced by the generated set's (paper's best)
  pretrain_with_generated: true   # Algorithm 2: pre-train on the original and the generated set
  ablations:              # each its own target: results/ablation_{replace,mask,panoramas,rank}.csv
    set: outpaint         # the adapted set the replace-ratio, panorama-count and rank ablations vary
    mask_set: inpaint     # the inpainting set the mask ablation varies
    replace_prob: [0.0, 0.1, 0.3, 0.5, 0.7]    # Table 3
    mask_strategy: [PRM, SRM, ERM, HIM]        # Table 4
    max_panoramas: [1000, 2500, 4500, 6500]   # Table 5 (paper: 1000, 2500, 4500, 6500, 7705)
    rank: [8, 16, 32, 128]           # Figure 6 (paper's best: 64)

agent:                    # the DUET agent (panogenpp/agent): DUET's sizes, the paper's schedules
  threads: 4
  device: cuda
  tokenizer: {name: bert-base-uncased, vocab_size: 30522, max_length: 200}
  model: {hidden: 768, heads: 12, text_layers: 9, pano_layers: 2, cross_layers: 4, dropout: 0.1, max_text: 200,
          max_steps: 15, bert_init: bert-base-uncased}
  pretrain: {iterations: 100000, batch_size: 64, lr: 5.0e-5, weight_decay: 0.0, grad_clip: 5.0,
             tasks: {mlm: 1, mrm: 1, sap: 1}, generated_prob: 0.5, replace_candidates: true,
             checkpoint_every: 2500, stop_after: null}
  finetune: {iterations: 40000, batch_size: 8, lr: 1.0e-5, weight_decay: 0.0, grad_clip: 5.0, lambda_tf: 0.2,
             max_steps: 15, eval_every: 1000, eval_batch_size: 64, keep_per_episode: false,
             replace_candidates: true, stop_after: null}
