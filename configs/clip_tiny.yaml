# Pre-training of the embedded default's image encoder, patch 12 (models/tiny-clip-p12/; the workflow's
# models/tiny-clip descends from it: configs/clip_tiny_p8.yaml, clip_tiny_furnished.yaml, then
# clip_tiny_rooms.yaml): a tiny transformers CLIPModel trained contrastively (symmetric InfoNCE) on
# the generic image-caption corpus that the tiny diffusion models use (never on the target houses).
#   python -m panogenpp.features.pretrain --config configs/clip_tiny.yaml --out models/tiny-clip-p12
# Everything that reproduces the committed weights is here: the run trains max_steps steps (`minutes`
# is only a cap, turned into a step count after 20 steps, so a machine slower than 1.1 s/step trains fewer).
# (Trained on the corpus as drawn before LAYOUT_VERSION 2, the compact furniture: commit f8f1830.)
seed: 11
threads: 2
work_dir: work/pretrain_clip24k     # checkpoints and the tokenizer (resumable; a checkpoint of other settings is an error)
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
  image_size: 96                    # views are resized (shortest edge) and centre-cropped to this, as CLIP does
  patch_size: 12                    # 8x8 = 64 patches (64 px / patch 8 in the first run: 39% probe)
  vision: {hidden_size: 128, intermediate_size: 384, num_hidden_layers: 4, num_attention_heads: 4}
  text: {hidden_size: 96, intermediate_size: 288, num_hidden_layers: 2, num_attention_heads: 4}
  projection_dim: 128
  vocab_size: 1024                  # byte-level BPE trained on the corpus captions
  max_length: 32

train:
  minutes: 150                      # a cap; the 8,000 steps took 65.7 min on 2 threads
  max_steps: 8000                   # session 10's model: 4,000 steps on 8,000 images (probe 67.6 % per view)
  batch_size: 128
  lr: 1.0e-3
  weight_decay: 0.05
  warmup_steps: 40
  ema_decay: 0.99
  color_gain: 0.3                   # per-channel gains 1 +- 0.3 and brightness 1 +- 0.3: colour is not the room
  channel_shuffle: 0.5              # share of images with their RGB channels permuted
  strip_colours: true               # colour words removed from the training captions
  save_dtype: float16               # the committed weights (loaded as float32)
