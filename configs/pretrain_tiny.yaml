# Pre-training of the embedded default's tiny base diffusion models (models/tiny-sd/).
# python -m panogenpp.diffusion.pretrain --config configs/pretrain_tiny.yaml --out models/tiny-sd
# Everything that reproduces the committed weights is here. Phase budgets are wall-clock minutes
# of training (resumed runs continue the remaining budget); max_steps caps them as well.
seed: 7
threads: 2                         # with OMP_WAIT_POLICY=PASSIVE (set by pretrain.py)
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
    families: [vivid, random, dark, monochrome, industrial]
  heldout:                         # TARGET-domain views, only for measuring the VAE; never trained on
    seed: 1000
    split: heldout_target
    n_images: 250
    views_per_house: 2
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

phases:
  vae:
    minutes: 39
    max_steps: 100000
    batch_size: 16
    crop: [64, 64]                   # fully convolutional: train on random crops, measure on full views
    lr: 1.0e-3
    warmup_steps: 50
    kl_weight: 1.0e-6
    l2_weight: 1.0                   # loss = L1 + l2_weight * L2 + kl_weight * KL
    color_gain: 0.25                 # per-channel gains 1 +- 0.25 (added at step 2036 of the committed run)
  text2img:
    minutes: 85                      # 19 in the first run (blobs); extended in session 2
    max_steps: 100000
    batch_size: 32
    lr: 1.0e-3
    text_lr: 5.0e-4
    warmup_steps: 100
    caption_dropout: 0.1             # classifier-free guidance
    ema_decay: 0.995
  text2img_mean:                     # continued from the text2img EMA weights on posterior means (the
    latents: mean                    # tiny VAE's posterior std is 0.26x the latents' std: noise the UNet
    minutes: 45                      # cannot predict at low t; sampling made tiles of it). Session 4 ran
                                     # it and inpaint with --init-from models/tiny-sd --start-phase text2img_mean
    max_steps: 100000
    batch_size: 32
    lr: 5.0e-4
    text_lr: 2.5e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.995
  text2img_snr:                      # continued from text2img_mean with min-SNR-5 weighting (session 5:
    latents: mean                    # text changed the epsilon loss by only 1-4 %; see pretrain.py)
    snr_gamma: 5.0                   # --init-from models/tiny-sd --start-phase text2img_snr
    minutes: 55
    max_steps: 100000
    batch_size: 32
    lr: 5.0e-4
    text_lr: 5.0e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.995
  text2img_offset:                   # continued from text2img_snr with offset noise (session 5: the initial
    latents: mean                    # noise's channel means set a sample's colour, correlation 0.90-0.97)
    offset_noise: 0.1                # --init-from models/tiny-sd --start-phase text2img_offset
    snr_gamma: 5.0                   #   --stop-after text2img_offset
    minutes: 18
    max_steps: 100000
    batch_size: 32
    lr: 3.0e-4
    text_lr: 0.0                     # the text encoder stays that of inpaint's training
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.99
  text2img_offset2:                  # session 6: offset 0.1 moved the slope of the predicted epsilon on the
    latents: mean                    # noise's channel means only to 0.010; a 6-min probe at 0.3 reached 0.35
    offset_noise: 0.3                # --init-from models/tiny-sd --start-phase text2img_offset2
    snr_gamma: 5.0                   #   --stop-after text2img_offset2 (run beside inpaint_offset2, 1 thread each)
    minutes: 70
    max_steps: 100000
    batch_size: 32
    lr: 3.0e-4
    text_lr: 0.0
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.995
  inpaint:
    latents: mean                    # retrained from the text2img_snr UNet (session 4: from text2img_mean,
    snr_gamma: 5.0                   # 24 min, no weighting)
    minutes: 25
    max_steps: 100000
    batch_size: 16                   # each step also VAE-encodes the masked images
    lr: 8.0e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.99
    full_mask_prob: 0.15             # as SD-inpainting, some samples are masked everywhere
  inpaint_offset:                    # the inpaint UNet continued with offset noise (session 5, run beside
    latents: mean                    # text2img_offset: --init-from models/tiny-sd --start-phase inpaint_offset)
    offset_noise: 0.1
    snr_gamma: 5.0
    minutes: 18
    max_steps: 100000
    batch_size: 16
    lr: 4.0e-4
    warmup_steps: 50
    caption_dropout: 0.1
    ema_decay: 0.99
    full_mask_prob: 0.15
  inpaint_offset2:                   # --init-from models/tiny-sd --start-phase inpaint_offset2
    latents: mean
    offset_noise: 0.3
    snr_gamma: 5.0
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
