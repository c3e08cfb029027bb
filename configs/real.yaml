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
  mask_strategy: PRM
  checkpoint_every: 1000
  max_panoramas: null     # Table 5 sweeps 1,000 to 7,705

generate:
  splits: [train]
  max_per_scan: null
  steps: 50
  guidance_scale: 7.5
  batch_size: 16
  group_size: 4
  keep: 0.5
  loop_closure: true
  paste_back: true
  mask_strategy: PRM      # centre crop 128x128 on a 512x512 view
  sets:
    panogen: {setting: outpaint, adapters: false}
    inpaint: {setting: inpaint, adapters: true}
    outpaint: {setting: outpaint, adapters: true}
