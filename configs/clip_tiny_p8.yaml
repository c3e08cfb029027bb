# Fine-tuning of the embedded default's image encoder at patch 8 (models/tiny-clip-p8): the patch-12
# model of configs/clip_tiny.yaml (models/tiny-clip-p12), its patches re-cut to 8 px (12x12 = 144 tokens
# on the 96-px crop; `pretrain.resize_patches`) and trained further on the same corpus, so that the
# features resolve the finishes' textures (grout, wallpaper, planks: a few pixels at 128x96).
#   python -m panogenpp.features.pretrain --config configs/clip_tiny.yaml --out models/tiny-clip-p12
#   python -m panogenpp.features.pretrain --config configs/clip_tiny_p8.yaml --out models/tiny-clip-p8
# `minutes` is only a cap, turned into a step count after 20 steps.
# (Trained on the corpus as drawn before LAYOUT_VERSION 2, the compact furniture: commit f8f1830.)
seed: 11
threads: 2
work_dir: work/pretrain_clip_p8     # checkpoints (resumable; a checkpoint of other settings is an error)
checkpoint_minutes: 2

corpus:                             # configs/pretrain_tiny.yaml's generic looks, 3x its houses, drawn with room finishes
  cache_dir: work/clip_corpus24k
  width: 128
  height: 96
  vfov_deg: 60
  max_elev_deg: 35
  supersample: 2
  workers: 2
  generic: {seed: 2000, split: pretrain, n_images: 24000, views_per_house: 6, room_finishes: true,
            families: [vivid, random, dark, monochrome, industrial]}
  heldout:                          # target-domain views, only measured (retrieval), never trained on
    {seed: 1000, split: heldout_target, n_images: 250, views_per_house: 2, room_finishes: true,
     families: [warm, classic, rustic, modern, pastel]}

model:
  init_from: models/tiny-clip-p12     # every setting below but patch_size must be the folder's
  image_size: 96                    # views are resized (shortest edge) and centre-cropped to this, as CLIP does
  patch_size: 8                     # 12x12 = 144 patches (the init model: 12, 8x8 = 64)
  vision: {hidden_size: 128, intermediate_size: 384, num_hidden_layers: 4, num_attention_heads: 4}
  text: {hidden_size: 96, intermediate_size: 288, num_hidden_layers: 2, num_attention_heads: 4}
  projection_dim: 128
  vocab_size: 1024                  # (with init_from the folder's tokenizer is kept: 510 tokens)
  max_length: 32

train:
  minutes: 120                      # a cap (the run: 82 min on 2 threads, 1.6-2.3 s/step)
  max_steps: 2655                   # what the committed model trained (a 100-minute cap then set it)
  batch_size: 128
  lr: 3.0e-4
  weight_decay: 0.05
  warmup_steps: 100
  ema_decay: 0.99
  color_gain: 0.3                   # per-channel gains 1 +- 0.3 and brightness 1 +- 0.3: colour is not the room
  channel_shuffle: 0.5              # share of images with their RGB channels permuted
  strip_colours: true               # colour words removed from the training captions
  save_dtype: float16               # the committed weights (loaded as float32)
