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
