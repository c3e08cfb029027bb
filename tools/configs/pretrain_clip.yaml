# The last run of the embedded default's image encoder (models/tiny-clip): the room term
# (train.room_weight) on top of its init model, each image also classified against the zero-shot
# room prompts ("a photo of a kitchen", ...) at the room its caption names.
#   python -m tools.pretrain_clip --config tools/configs/pretrain_clip.yaml --out models/tiny-clip
# model.init_from is the run before it; models/tiny-clip/README.md gives the whole chain and the
# commit that still holds each earlier model. `minutes` is only a cap, turned into a step count
# after 20 steps.
seed: 11
threads: 1
work_dir: work/pretrain_clip_rooms          # checkpoints (resumable; a checkpoint of other settings is an error)
checkpoint_minutes: 2

corpus:                             # tools/configs/pretrain_sd.yaml's generic looks, 3x its houses, with room finishes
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
  init_from: models/tiny-clip-furnished  # every setting below but patch_size must be the folder's
  image_size: 96                    # views are resized (shortest edge) and centre-cropped to this, as CLIP does
  center_crop: true                 # CLIP's preprocessing (false: the whole view squashed to the square)
  patch_size: 8                     # 12x12 = 144 patches, as the init model
  vision: {hidden_size: 128, intermediate_size: 384, num_hidden_layers: 4, num_attention_heads: 4}
  text: {hidden_size: 96, intermediate_size: 288, num_hidden_layers: 2, num_attention_heads: 4}
  projection_dim: 128
  vocab_size: 1024                  # (with init_from the folder's tokenizer is kept: 510 tokens)
  max_length: 32

train:
  minutes: 30                       # a cap
  max_steps: 500
  batch_size: 128
  lr: 2.0e-4
  weight_decay: 0.05
  warmup_steps: 50
  ema_decay: 0.99
  room_weight: 2.0                  # + 2 x the zero-shot room cross-entropy at the caption's room (clip_loss)
  color_gain: 0.3                   # per-channel gains 1 +- 0.3 and brightness 1 +- 0.3: colour is not the room
  channel_shuffle: 0.5              # share of images with their RGB channels permuted
  strip_colours: true               # colour words removed from the training captions
  save_dtype: float16               # the committed weights (loaded as float32)
