# The rehearsal of the real run: configs/real.yaml with only the data, the model folders, the device, the
# dtypes and the sizes of the work changed. Every model is a random-weight stand-in with the published
# architecture (python -m tools.standins models/standins), every image is at the real size (1024 x 1024
# skybox faces, 640 x 480 views, 512 x 512 diffusion frames). The dtypes: real.yaml's bfloat16 can stay
# on a CPU with bf16 units (AMX, avx512_bf16); on an AVX2-only CPU torch emulates it, 7x slower than
# float32 (the BLIP-2 stand-in's ViT-g: 214 s against 31 s for 8 views), so this file runs float32, and
# tests/test_standins.py runs the bf16 code paths on the small stand-ins. An overlay of real.yaml:
#   python -m tools.standins models/standins
#   snakemake --cores 2 results/rehearsal/r2r_table.csv --configfile configs/real.yaml configs/rehearsal.yaml
# benchmarks/RESULTS.md ("The rehearsal") has its time and each rule's memory beside profiles/slurm's requests.
data_dir: data/rehearsal
results_dir: results/rehearsal
work_dir: work/rehearsal

world:                    # three Matterport3D-shaped scans (train, val_unseen, test) from the world generator
  houses: {train: 1, val_unseen: 1, test: 1}
  viewpoints: [10, 14]
  two_floor_prob: 0.3
  room_finishes: true
  split: house
  families: {all: [warm, classic, rustic, modern, pastel], train: [warm, classic, rustic], heldout: [modern, pastel]}
  skybox: {size: 1024, supersample: 1, jpeg_quality: 95, small: true}   # Matterport3D's skybox faces
  episodes: {train: 24, val_seen: 4, val_unseen: 10, test: 10}
  r4r: {threshold: 3.0, max_paths: 300}

captions:
  model: models/standins/Salesforce/blip2-flan-t5-xxl
  device: cpu
  dtype: float32
  max_new_tokens: 10      # BLIP-2's captions end after about 10 tokens; random weights never end one

diffusion:
  text2img: models/standins/stabilityai/stable-diffusion-2-1-base
  inpaint: models/standins/stabilityai/stable-diffusion-2-inpainting
  device: cpu
  dtype: float32
  threads: 2

adapt:                    # rank 64 at 512 x 512 with gradient checkpointing: real.yaml's
  batch_size: 2           # real: 8 (a float32 step at 8 takes minutes on 2 CPU cores)
  steps: 2
  checkpoint_every: 1
  mixed_precision: "no"

generate:
  max_per_scan: 1         # one panorama per set (the train scan's)
  steps: 1                # denoising steps (real: 50), with real.yaml's guidance (two UNet passes a step)
  sets:
    panogen: {models: {inpaint: models/standins/stable-diffusion-v1-5/stable-diffusion-inpainting}}

features:
  encoder: models/standins/openai/clip-vit-base-patch16
  logits_model: models/standins/google/vit-base-patch16-224
  device: cpu

experiments: {seeds: [0]}

agent:                    # DUET's width and depth, LXMERT's initialisation, the batch sizes: real.yaml's
  device: cpu
  threads: 2
  tokenizer: {name: models/standins/bert-base-uncased}
  model: {lxmert_init: models/standins/unc-nlp/lxmert-base-uncased}
  pretrain: {iterations: 2, checkpoint_every: 1}
  finetune: {iterations: 2, eval_every: 2}
