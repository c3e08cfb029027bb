# Tiny config for the end-to-end tests: three houses, small skyboxes.
seed: 7
data_dir: data/test_world
results_dir: results/test
work_dir: work/test

world:
  houses: {train: 1, val_unseen: 1, test: 1}
  viewpoints: [12, 24]
  two_floor_prob: 0.5
  families:
    train: [warm]
    heldout: [modern]
  skybox: {size: 64, supersample: 1, jpeg_quality: 90, small: true}
  episodes: {train: 6, val_seen: 2, val_unseen: 4, test: 4}
  r4r: {threshold: 3.0, max_paths: 40}

views: {source: skybox, width: 64, height: 48, vfov: 60, format: png}
panoramas: {width: 128, height: 64}
captions:
  backend: world
  model: Salesforce/blip2-flan-t5-xxl
  prompt: "a photo of"
  batch_size: 16
  dtype: float32
  device: cpu
  max_new_tokens: 20
  splits: [train]

diffusion:                # base models: a diffusers folder or model id each
  text2img: models/tiny-sd/text2img     # real: stabilityai/stable-diffusion-2-1-base
  inpaint: models/tiny-sd/inpaint       # real: stabilityai/stable-diffusion-2-inpainting
  device: cpu
  dtype: float32          # float32 | bfloat16 | float16
  attention: sdpa         # sdpa | slicing | xformers

adapt:                    # LoRA domain adaptation (Algorithm 1); real: rank 64, lr 1e-7, batch 8, 40000 steps
  rank: 8
  alpha: 8
  dropout: 0.0
  text_encoder: true      # also adapt the CLIP text encoder's attention
  lr: 1.0e-4              # constant
  weight_decay: 0.0
  batch_size: 2
  grad_accum: 1
  steps: 6
  resolution: [64, 48]   # width, height the views are trained at
  mixed_precision: "no"   # no | bf16
  gradient_checkpointing: false
  min_snr_gamma: null     # e.g. 5.0 for min-SNR weighting
  mask_strategy: PRM      # masks of the inpainting adapter: PRM | SRM | ERM | HIM
  checkpoint_every: 3
  max_panoramas: null     # null: every training panorama (Table 5 sweeps this)

generate:                 # new environments (Section 3.3); each set is a rule output per scan
  splits: [train]         # scans of these splits get generated panoramas
  max_per_scan: 2         # viewpoints per scan (a seeded sample); null: all
  steps: 2               # denoising steps
  guidance_scale: 4.0
  batch_size: 16          # views per pipeline call
  group_size: 2           # panoramas generated together (their views batched)
  keep: 0.5               # outpainting: share of each canvas kept from its source view
  loop_closure: true      # outpainting: the last horizon view sees both neighbours
  paste_back: true        # inpainting: kept pixels pasted back exactly
  mask_strategy: PRM      # inpainting masks: PRM | SRM | ERM | HIM (Table 4)
  sets:                   # name: setting, with or without the LoRA adapters
    panogen: {setting: outpaint, adapters: false}      # the PanoGen baseline
    inpaint: {setting: inpaint, adapters: true}        # PanoGen++, inpainting setting
    outpaint: {setting: outpaint, adapters: true}      # PanoGen++, outpainting setting
