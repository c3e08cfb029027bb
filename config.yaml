# The embedded default: a procedural world in Matterport3D/R2R formats and tiny models,
# sized to run the whole pipeline on a 2-core laptop CPU.
seed: 0
data_dir: data/world
results_dir: results
work_dir: work            # intermediate files: views, captions, weights, generated views, features

world:
  houses: {train: 8, val_unseen: 3, test: 2}
  viewpoints: [12, 24]
  two_floor_prob: 0.3
  families:
    train: [warm, classic, rustic]      # training houses
    heldout: [modern, pastel]           # val_unseen and test houses: a different look
  skybox: {size: 256, supersample: 1, jpeg_quality: 95, small: true}
  episodes: {train: 24, val_seen: 4, val_unseen: 10, test: 10}
  r4r: {threshold: 3.0, max_paths: 300}

views:                    # the 36 discretised views (real R2R: 640x480 at 60 degrees, jpg)
  source: skybox          # skybox | skybox_small | equirect
  width: 128
  height: 96
  vfov: 60
  format: png

panoramas: {width: 512, height: 256}   # stitched equirect panoramas

captions:
  backend: world          # world (from the world's metadata) | blip2
  model: Salesforce/blip2-flan-t5-xxl  # id or local folder, for the blip2 backend
  prompt: "a photo of"
  batch_size: 16
  dtype: float32          # float32 | bfloat16 | float16
  device: cpu
  max_new_tokens: 30
  splits: [train]         # scans of these splits are captioned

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
  batch_size: 8
  grad_accum: 1
  steps: 200
  resolution: [128, 96]   # width, height the views are trained at
  mixed_precision: "no"   # no | bf16
  gradient_checkpointing: false
  min_snr_gamma: null     # e.g. 5.0 for min-SNR weighting
  mask_strategy: PRM      # masks of the inpainting adapter: PRM | SRM | ERM | HIM
  checkpoint_every: 50
  max_panoramas: null     # null: every training panorama (Table 5 sweeps this)

generate:                 # new environments (Section 3.3); each set is a rule output per scan
  splits: [train]         # scans of these splits get generated panoramas
  max_per_scan: 3         # viewpoints per scan (a seeded sample); null: all
  steps: 10               # denoising steps
  guidance_scale: 4.0
  batch_size: 16          # views per pipeline call
  group_size: 4           # panoramas generated together (their views batched)
  keep: 0.5               # outpainting: share of each canvas kept from its source view
  loop_closure: true      # outpainting: the last horizon view sees both neighbours
  paste_back: true        # inpainting: kept pixels pasted back exactly
  mask_strategy: PRM      # inpainting masks: PRM | SRM | ERM | HIM (Table 4)
  sets:                   # name: setting, with or without the LoRA adapters
    panogen: {setting: outpaint, adapters: false}      # the PanoGen baseline
    inpaint: {setting: inpaint, adapters: true}        # PanoGen++, inpainting setting
    outpaint: {setting: outpaint, adapters: true}      # PanoGen++, outpainting setting
