# Pre-training of the embedded default's tiny base diffusion models (models/tiny-sd/).
#   python -m tools.pretrain_sd --config tools/configs/pretrain_sd.yaml --out models/tiny-sd
# The phases run in order (tools/pretrain_sd.py); a phase's budget is wall-clock minutes of training
# (a resumed run continues the rest), capped by max_steps. models/tiny-sd/README.md says how the
# committed weights were made (phase by phase, with --init-from) and what each phase changed.
seed: 7
threads: 2                         # with OMP_WAIT_POLICY=PASSIVE (set by tools/pretrain_sd.py)
work_dir: work/pretrain            # checkpoints, latents cache, state.json (resumable)
checkpoint_minutes: 4

corpus:
  cache_dir: work/pretrain_corpus
  width: 128
  height: 96
  vfov_deg: 60
  max_elev_deg: 35
  supersample: 2
  workers: 2
  generic:                         # the "web-scale" stand-in: looks that are not the target domain
    seed: 2000
    split: pretrain
    n_images: 8000
    views_per_house: 6
    room_finishes: false           # the houses' walls everywhere (the workflow's world finishes rooms by type)
    families: [vivid, random, dark, monochrome, industrial]
  heldout:                         # TARGET-domain views, only for measuring the VAE; never trained on
    seed: 1000
    split: heldout_target
    n_images: 250
    views_per_house: 2
    room_finishes: false
    families: [warm, classic, rustic, modern, pastel]

models:
  vae:
    block_out_channels: [32, 64, 64]   # 3 levels -> downsampling factor 4: 128x96 -> 32x24 latents
    layers_per_block: 1
    latent_channels: 4
    norm_num_groups: 16
    mid_block_add_attention: false
  unet:
    block_out_channels: [32, 64, 128]  # measured 2.0 s/step at batch 32 on 2 shared cores ([64, 96, 128]: 5.9)
    layers_per_block: 1
    down_block_types: [DownBlock2D, CrossAttnDownBlock2D, CrossAttnDownBlock2D]
    up_block_types: [CrossAttnUpBlock2D, CrossAttnUpBlock2D, UpBlock2D]
    attention_head_dim: 4              # diffusers' legacy name: number of heads
    norm_num_groups: 32
    sample_size: 32                    # latent width; pipelines are called with width=128, height=96
  text:
    hidden_size: 128
    intermediate_size: 512
    num_hidden_layers: 3
    num_attention_heads: 4
    max_length: 32
    vocab_size: 1024
  scheduler:                           # SD's scaled-linear betas, epsilon prediction
    num_train_timesteps: 1000
    beta_start: 0.00085
    beta_end: 0.012
    beta_schedule: scaled_linear
    prediction_type: epsilon

phases:                            # in order: the vae phase, the text2img phases, the inpaint phases
  - name: vae
    kind: vae
    minutes: 39
    max_steps: 100000
    batch_size: 16
    crop: [64, 64]                   # fully convolutional: train on random crops, measure on full views
    lr: 1.0e-3
    warmup_steps: 50
    kl_weight: 1.0e-6
    l2_weight: 1.0                   # loss = L1 + l2_weight * L2 + kl_weight * KL
    color_gain: 0.25                 # per-channel gains 1 +- 0.25: the VAE must keep any colour cast
  - name: text2img
    kind: text2img
    latents: sample                  # posterior samples, as SD trains
    snr_gamma: null
    offset_noise: 0.0
    minutes: 85
    max_steps: 100000
    batch_size: 32
    lr: 1.0e-3
    text_lr: 5.0e-4
    warmup_steps: 100
    caption_dropout: 0.1             # classifier-free guidance
    ema_decay: 0.995
  - name: text2img_mean
    kind: text2img
    latents: mean                    # the tiny VAE's posterior std is 0.26x the latents' std: noise the UNet
    snr_gamma: null                  # cannot predict at low t (sampling made tiles of it); SD's is far tighter
    offset_noise: 0.0
    minutes: 45
    max_steps: 100000
    batch_size: 32
    lr: 5.0e-4
    text_lr: 2.5e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.995
  - name: text2img_snr
    kind: text2img
    latents: mean
    snr_gamma: 5.0                   # min-SNR weighting: the training signal moves to the steps that set the layout
    offset_noise: 0.0
    minutes: 55
    max_steps: 100000
    batch_size: 32
    lr: 5.0e-4
    text_lr: 5.0e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.995
  - name: text2img_offset
    kind: text2img
    latents: mean
    snr_gamma: 5.0
    offset_noise: 0.1                # without it the initial noise's channel means set a sample's colour
    minutes: 18
    max_steps: 100000
    batch_size: 32
    lr: 3.0e-4
    text_lr: 0.0                     # the text encoder stays the one the inpainting UNet trains with
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.99
  - name: text2img_offset2
    kind: text2img
    latents: mean
    snr_gamma: 5.0
    offset_noise: 0.3                # at 32x24 latents 0.1 barely moved the epsilon's slope on the noise's means
    minutes: 70
    max_steps: 100000
    batch_size: 32
    lr: 3.0e-4
    text_lr: 0.0
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.995
  - name: inpaint
    kind: inpaint                    # starts from the text-to-image UNet of the phase before it
    latents: mean
    snr_gamma: 5.0
    offset_noise: 0.0
    minutes: 25
    max_steps: 100000
    batch_size: 16                   # each step also VAE-encodes the masked images
    lr: 8.0e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.99
    full_mask_prob: 0.15             # as SD-inpainting, some samples are masked everywhere
  - name: inpaint_offset
    kind: inpaint
    latents: mean
    snr_gamma: 5.0
    offset_noise: 0.1
    minutes: 18
    max_steps: 100000
    batch_size: 16
    lr: 4.0e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.99
    full_mask_prob: 0.15
  - name: inpaint_offset2
    kind: inpaint
    latents: mean
    snr_gamma: 5.0
    offset_noise: 0.3
    minutes: 70
    max_steps: 100000
    batch_size: 16
    lr: 4.0e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.995
    full_mask_prob: 0.15

samples:
  steps: 40
  guidance_scale: 4.0
  seeds: [0, 1, 2, 3]
  prompts:
    - a photo of a kitchen with a stove and a refrigerator
    - a photo of a bedroom with a bed
    - a photo of a bathroom with a toilet and a sink
    - a photo of a living room with a sofa
