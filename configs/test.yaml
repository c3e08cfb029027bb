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
