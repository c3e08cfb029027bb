# The embedded default: a procedural world in Matterport3D/R2R formats and tiny models,
# sized to run the whole pipeline on a 2-core laptop CPU.
seed: 0
data_dir: data/world
results_dir: results
work_dir: work            # intermediate files: views, captions, weights, generated views, features

world:
  houses: {train: 7, val_unseen: 3, test: 2}
  viewpoints: [12, 24]
  two_floor_prob: 0.3
  room_finishes: true     # walls and floors by room type (tiled kitchens, carpeted bedrooms)
  # how houses get their split. house: R2R's protocol, every house's style, finishes and furniture drawn
  # from one population (families.all) and the houses dealt to the splits by a seeded permutation, so
  # held-out houses are new houses, not a new look. style: a domain-shift world, training houses drawn
  # from families.train and val_unseen/test houses from families.heldout
  split: house              # house | style
  families:
    all: [warm, classic, rustic, modern, pastel]   # split: house, every house's family
    train: [warm, classic, rustic]      # split: style, training houses
    heldout: [modern, pastel]           # split: style, val_unseen and test houses: a different look
  skybox: {size: 192, supersample: 1, jpeg_quality: 95, small: true}  # 192: a view's 2.1 px/degree, as 1024 faces are for 640 x 480 views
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
  # blip2 decoding: LAVIS's generate() defaults, as PanoGen captioned (beam search of 5, 1 to 30 tokens)
  num_beams: 5
  min_new_tokens: 1
  max_new_tokens: 30
  prepend_prompt: false   # blip2: stored as BLIP-2 decodes it, as PanoGen stored its captions ("a kitchen with a
                          # sink"); true: after the prompt ("a photo of a kitchen with a sink"), as the world's read
  splits: [train]         # scans of these splits are captioned

diffusion:                # base models: a diffusers folder or model id each
  text2img: models/tiny-sd/text2img     # real: stabilityai/stable-diffusion-2-1-base
  inpaint: models/tiny-sd/inpaint       # real: stabilityai/stable-diffusion-2-inpainting
  device: cpu
  dtype: float32          # float32 | bfloat16 | float16
  attention: sdpa         # sdpa | slicing | xformers
  vae_slicing: true       # the VAE one image at a time: less memory; as fast with 1 thread
  threads: 1  # per adapt/generate job: on 2 cores two 1-thread jobs beat one 2-thread job

adapt:                    # LoRA domain adaptation (Algorithm 1); real: rank 64, lr 1e-7, batch 8, 40000 steps
  rank: 8
  alpha: 8
  dropout: 0.0
  unet_targets: self_attention   # the UNet's LoRA: self_attention (attn1's q, k, v, out: the paper's Section 3.2) |
                          # all_attention (attn1 and the cross-attention attn2)
  text_encoder: true      # also adapt the CLIP text encoder's attention (the paper: the text encoder and the U-Net)
  lr: 1.0e-4              # constant
  weight_decay: 0.0
  batch_size: 8
  grad_accum: 1
  steps: 50                # the demo's; configs/study.yaml trains long enough to move what is drawn
  resolution: [128, 96]   # width, height the views are trained at
  mixed_precision: "no"   # no | bf16
  gradient_checkpointing: false
  min_snr_gamma: null     # e.g. 5.0 for min-SNR weighting
  noise_offset: 0.3       # offset noise, as models/tiny-sd was pre-trained (its README); SD 2.1: 0
  mask_strategy: [PRM, HIM]  # inpainting adapter's masks, one drawn per mask: PRM for the inpainting
                          # setting, HIM's halves for outpainting's canvases (PRM alone: 4-6 FID worse in both)
  checkpoint_every: 25
  max_panoramas: null     # null: every training panorama (Table 5 sweeps this)

generate:                 # new environments (Section 3.3); each set is a rule output per scan
  splits: [train]         # scans of these splits get generated panoramas
  max_per_scan: 1         # viewpoints per scan (a seeded sample); null: all (configs/study.yaml). 1 and 4 steps keep the demo in 15 min on 2 cores
  job_per: set            # one job per set: libraries and models load once (375 core-s for the 24 scans, not 546); scan: one job per (set, scan)
  steps: 4                # denoising steps (real: 50)
  guidance_scale: 4.0
  batch_size: 16          # views per pipeline call
  group_size: 4           # panoramas generated together (their views batched)
  frame: null             # [width, height] the pipelines draw at, each view resized to the views' size after;
                          # null: the views' size (the default's models and adapters are trained at it)
  # outpainting as PanoGen's image_outpainting.py makes it (the paper's Fig. 2: PanoGen++ outpainting follows it
  # "for fair comparison"); a set may set canvas, loop_closure, paste_back and schedulers itself
  keep: 0.5               # outpainting: share of each canvas kept from its source view (PanoGen: 256 of 512)
  canvas: shift           # outpainting canvases: shift (PanoGen's: the source slid by `keep`, the rest white) |
                          # reproject (the source seen from the target camera)
  loop_closure: false     # outpainting: the last horizon view sees both neighbours (PanoGen's does not)
  paste_back: false       # false: each view as the pipeline drew it, kept band included (PanoGen saves the raw
                          # output); true: the kept pixels pasted back exactly
  mask_strategy: PRM      # inpainting masks: PRM | SRM | ERM | HIM (Table 4)
  schedulers: {text2img: EulerDiscreteScheduler, inpaint: null}   # a diffusers scheduler class per model kind;
                          # null: the model's own. PanoGen: Euler for SD 2.1-base's first view, the
                          # inpainting model's own for the rest
  sets:                   # the tables' rows: name: setting, with or without the LoRA adapters, and the generate
                          # keys it sets itself
    # PanoGen and PanoGen++ outpainting differ by the adapters alone here; in configs/real.yaml also by the base
    # inpainting model (PanoGen's SD 1.5 inpainting, PanoGen++'s SD 2 inpainting)
    panogen: {setting: outpaint, adapters: false, label: "PanoGen"}
    inpaint: {setting: inpaint, adapters: true, paste_back: true, label: "PanoGen++ inpainting"}   # PRM's crop exact
    outpaint: {setting: outpaint, adapters: true, label: "PanoGen++ outpainting"}
  extra_sets:             # sets in no table, built when a target names them (work/generated/reproject/...,
                          # an experiment reproject-p50); the layout of sets
    reproject: {setting: outpaint, adapters: true, canvas: reproject, loop_closure: true, paste_back: true,
                label: "PanoGen++ outpainting (reprojected canvases)"}
    # the controls (panogenpp/controls.py; rows of the study's tables: experiments.extra_rows): the world renders
    # each covered viewpoint again in another style of the same distribution (needs the world), or each
    # covered viewpoint gets another covered viewpoint's original views
    restyled: {setting: restyle, label: "Restyled (positive control)"}
    shuffled: {setting: shuffle, label: "Shuffled (negative control)"}

# ---- features and quality (issue 6): rules/features.smk, rules/quality.smk
features:                 # view features for the agent: {work}/features/{set}.hdf5, DUET's layout
  encoder: models/tiny-clip   # a transformers CLIPModel folder or id (real: openai/clip-vit-base-patch16)
  pre_projection: false   # true: the vision tower's pooled features (768-d on ViT-B/16), not the projection
  crops: 1                # 1: CLIP's centre crop of each view | 3: mean over left/centre/right crops (whole view, 3x)
  logits: zero_shot       # columns appended after the features: zero_shot (world rooms + objects) | imagenet | none
  logits_model: null      # logits imagenet: an ImageNet classifier folder or id (DUET: ViT-B/16)
  prompt: "a photo of"    # zero-shot class prompts: "a photo of a kitchen"
  zero_shot_classes:      # logits zero_shot: each column's class (the file's logits_classes) and what its prompt
                          # names after `prompt`: the embedded world's room types, then its other objects
    {living room: a living room, kitchen: a kitchen, bedroom: a bedroom, bathroom: a bathroom,
     dining room: a dining room, office: an office, laundry room: a laundry room, hallway: a hallway,
     stairs: a staircase, door: a door, window: a window, bed: a bed, nightstand: a nightstand, lamp: a lamp,
     wardrobe: a wardrobe, sofa: a sofa, armchair: an armchair, coffee table: a coffee table, tv: a tv,
     cabinet: a cabinet, rug: a rug, plant: a plant, dining table: a dining table, chair: a chair,
     counter: a counter, sink: a sink, refrigerator: a refrigerator, stove: a stove, toilet: a toilet,
     mirror: a mirror, bathtub: a bathtub, desk: a desk, computer: a computer, bookshelf: a bookshelf,
     washing machine: a washing machine, dryer: a dryer, shelves: a shelf, bench: a bench, picture: a picture}
  batch_size: 64
  device: cpu
  dtype: float32          # float32 | bfloat16 | float16

quality:                  # Table 6: {results}/fid_table.csv, generated sets against the original views
  n_views: null           # views sampled per set (the paper: 10,000); null: all available
  extractor: auto         # auto (inception when inception_weights is given, else encoder) | inception | encoder
  inception_weights: null # pytorch-fid's pt_inception-2015-12-05-6726825d.pth (offline; needs pytorch-fid)
  kid_subsets: 100        # KID: mean of the unbiased MMD^2 over random subsets
  kid_subset_size: 1000   # (capped at the smaller set's size)
  fid_bootstrap: 20       # FID_std: FID's std over this many bootstrap resamples of the panoramas; 0: none
  difference_resamples: 200   # the FID differences between sets: paired bootstrap draws of the panoramas
  difference_level: 0.95      # and their interval's level
  room_probe: {l2: 1.0e-3, steps: 200}   # room_acc: the room-type probe's L2 and L-BFGS steps (bench_features.py's)

experiments:              # the result tables (panogenpp/experiments.py; rules/agent.smk)
  seeds: [0, 1]           # agent seeds; the tables show mean ± std over them
  replace_prob: 0.5       # p: each visited viewpoint's features replaced by the generated set's (paper's best)
  augment:                # a set's own fine-tuning augmentation, where it differs from agent.finetune's
    panogen: {replace_prob: 0.3}   # PanoGen's (its fine-tuning scripts: --aug_prob 0.3)
  extra_rows: []          # sets of generate.extra_sets that are rows of the main tables (after generate.sets') and
                          # Table 6: configs/study.yaml's controls
  pretrain_with_generated: true   # Algorithm 2: pre-train on the original and the generated set
  bootstrap: {resamples: 2000, level: 0.95}   # the tables' paired comparisons: seeds and episodes resampled
  paper_effect: 2.0       # the paper's R2R SR gain (+2 to +3 points): R2R's SR comparisons flag an MDE above it
  study_tables: [r2r_table, r4r_table, ablation_replace, fid_table]   # what the `study` target builds (docs/study.md)
  ablations:              # each its own target: results/ablation_{replace,mask,panoramas,rank}.csv
    set: outpaint         # the adapted set the replace-ratio, panorama-count and rank ablations vary
    mask_set: inpaint     # the inpainting set the mask ablation varies
    replace_prob: [0.0, 0.1, 0.3, 0.5, 0.7]    # Table 3
    mask_strategy: [PRM, SRM, ERM, HIM]        # Table 4
    max_panoramas: [8, 32]   # Table 5 (paper: 1000, 2500, 4500, 6500, 7705)
    rank: [4, 16]           # Figure 6 (paper's best: 64)

agent:                    # the DUET agent (panogenpp/agent); real sizes and schedules in configs/real.yaml
  threads: 1
  device: cpu
  max_objects: 20           # REVERIE: objects per viewpoint, the first in file order (DUET's --max_objects 20)
  tokenizer: {name: null, vocab_size: 1000, min_frequency: 1, max_length: 200}  # name null: a WordPiece trained on R2R_train
  # max_text / max_length 200, DUET's: R4R's joined instructions reach 131 tokens in the test world and 148 in the
  # study's (128 cut 27 of its 540 val_unseen ones); batches pad to their longest, so the bound costs nothing
  model: {hidden: 64, heads: 4, ffn: 256, text_layers: 1, pano_layers: 1, cross_layers: 1, dropout: 0.0, max_text: 200,
          max_steps: 15, bert_init: null, lxmert_init: null}
  pretrain: {iterations: 150, batch_size: 16, lr: 1.0e-3, lr_schedule: constant, warmup: 0, weight_decay: 0.0, grad_clip: 5.0,
             betas: [0.9, 0.98],   # DUET's r2r_pretrain.json
             tasks: {mlm: 1, mrm: 1, sap: 4, og: 1},   # SAP-heavy: at this budget SAP iterations drive SR; og: REVERIE's
             sap_samples: {full: 0.2, prefix: 0.4, off_path: 0.4},   # DUET's SapDataset: end_vp_pos_ratio 0.2, < 0.6, the rest
             # what an off_path draw is, per pre-training: DUET's R2RTextPathData makes it another prefix, its
             # ReverieTextPathData the shortest walk to a viewpoint off the path
             sap_off_path: {r2r: prefix, reverie: walk},
             mrm_whole_path: {r2r: 0.2, reverie: 1.0},   # MRM on the whole path, else a prefix: DUET's MrcDataset ratios
             extra_instructions: [],   # R2R pre-training's extra JSONL files in DUET's layout (PREVALENT's: configs/real.yaml)
             generated_prob: 0.5, replace_candidates: true, checkpoint_every: 75, stop_after: null}
  finetune: {iterations: 10, batch_size: 16, lr: 5.0e-5, lr_schedule: constant, warmup: 0, weight_decay: 0.0, grad_clip: 5.0,
             betas: [0.9, 0.999],   # DUET's fine-tuning: torch AdamW's defaults
             lambda_tf: 0.2, lambda_sample: 1.0,
             feat_dropout: 0.0,   # DUET's 0.4 in configs/real.yaml; the model keeps agent.model.dropout (DUET: 0.1)
             max_steps: 10,   # DUET's max_action_len: at most max_steps - 1 moves, then a forced stop
             eval_every: 10, eval_batch_size: 64, val_splits: [val_seen, val_unseen], keep_per_episode: false,
             ndh_navigator_path: 0.5, reverie_multi_endpoints: true,   # PanoGen's cvdn/env.py; DUET's run_reverie.sh
             replace_candidates: false, stop_after: null}   # candidates keep their original features, as in PanoGen's code
