# Tiny config for the end-to-end tests: three houses, small skyboxes.
seed: 7
data_dir: data/test_world
results_dir: results/test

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
