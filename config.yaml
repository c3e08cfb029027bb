# The embedded default: a procedural world in Matterport3D/R2R formats and tiny models,
# sized to run the whole pipeline on a 2-core laptop CPU.
seed: 0
data_dir: data/world
results_dir: results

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
