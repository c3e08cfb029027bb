$schema: "https://json-schema.org/draft/2020-12/schema"
title: panogenpp workflow configuration
type: object
additionalProperties: false
required: [seed, data_dir, results_dir, work_dir, world, views, panoramas, captions, diffusion, adapt, generate, features, quality, agent, experiments]
properties:
  seed:
    type: integer
    minimum: 0
    description: global seed; every random draw derives from (seed, stage, scan, viewpoint)
  data_dir:
    type: string
    description: Matterport3D-layout data folder (connectivity/, v1/scans/, annotations/)
  results_dir:
    type: string
    description: folder for tables, figures and the report
  work_dir:
    type: string
    description: folder for intermediate files (views, captions, weights, generated views, features)
  views:
    type: object
    additionalProperties: false
    required: [source, width, height, vfov, format]
    description: the 36 discretised views of each viewpoint
    properties:
      source: {enum: [skybox, skybox_small, equirect], description: "skybox, skybox_small or equirect"}
      width: {type: integer, minimum: 8, description: integer >= 8}
      height: {type: integer, minimum: 8, description: integer >= 8}
      vfov: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 180, description: "vertical field of view in degrees, (0, 180)"}
      format: {enum: [png, jpg], description: png or jpg}
  panoramas:
    type: object
    additionalProperties: false
    required: [width, height]
    description: stitched equirect panoramas (width = 2 x height)
    properties:
      width: {type: integer, minimum: 8}
      height: {type: integer, minimum: 4}
  captions:
    type: object
    additionalProperties: false
    required: [backend, model, prompt, batch_size, dtype, device, num_beams, min_new_tokens, max_new_tokens,
               prepend_prompt, splits]
    properties:
      backend: {enum: [world, blip2], description: world or blip2}
      model: {type: string, description: "model id or local folder for blip2 (e.g. Salesforce/blip2-flan-t5-xxl)"}
      prompt: {type: string}
      batch_size: {type: integer, minimum: 1}
      dtype: {enum: [float32, bfloat16, float16]}
      device: {type: string, description: "cpu, cuda, cuda:0, ..."}
      num_beams: {type: integer, minimum: 1, description: "blip2: beam search width, 1: greedy"}
      min_new_tokens: {type: integer, minimum: 0}
      max_new_tokens: {type: integer, minimum: 1}
      prepend_prompt: {type: boolean, description: "blip2: captions start with the prompt"}
      splits:
        type: array
        minItems: 1
        items: {enum: [train, val_unseen, test]}
        description: splits whose scans are captioned
  diffusion:
    type: object
    additionalProperties: false
    required: [text2img, inpaint, device, dtype, attention, vae_slicing, threads]
    description: the base text-to-image and inpainting models
    properties:
      threads: {type: integer, minimum: 1, description: "CPU threads of each adapt / generate job"}
      text2img: {type: string, description: "diffusers folder or model id (real: stabilityai/stable-diffusion-2-1-base)"}
      inpaint: {type: string, description: "diffusers folder or model id (real: stabilityai/stable-diffusion-2-inpainting)"}
      device: {type: string, description: "cpu, cuda, cuda:0, ..."}
      dtype: {enum: [float32, bfloat16, float16]}
      attention: {enum: [sdpa, slicing, xformers]}
      vae_slicing: {type: boolean, description: "decode / encode a batch one image at a time (AutoencoderKL.enable_slicing)"}
  adapt:
    type: object
    additionalProperties: false
    required: [rank, alpha, dropout, unet_targets, text_encoder, lr, weight_decay, batch_size, grad_accum, steps,
               resolution, mixed_precision, gradient_checkpointing, min_snr_gamma, noise_offset, mask_strategy,
               checkpoint_every, max_panoramas]
    description: LoRA domain adaptation (Algorithm 1)
    properties:
      rank: {type: integer, minimum: 1}
      alpha: {type: number, exclusiveMinimum: 0}
      dropout: {type: number, minimum: 0, maximum: 1}
      unet_targets:
        enum: [self_attention, all_attention]
        description: "the UNet's LoRA: attn1 (self-attention) or attn1 and attn2 (cross-attention)"
      text_encoder: {type: boolean}
      lr: {type: number, exclusiveMinimum: 0}
      weight_decay: {type: number, minimum: 0}
      batch_size: {type: integer, minimum: 1}
      grad_accum: {type: integer, minimum: 1}
      steps: {type: integer, minimum: 1}
      resolution:
        type: array
        items: {type: integer, minimum: 8}
        minItems: 2
        maxItems: 2
        description: "[width, height], divisible by the VAE's downsampling factor"
      mixed_precision: {enum: ["no", bf16]}
      gradient_checkpointing: {type: boolean}
      min_snr_gamma: {type: [number, "null"], exclusiveMinimum: 0}
      noise_offset: {type: number, minimum: 0, description: "offset noise std; the base model's pre-training value (0 for SD 2.1)"}
      mask_strategy:
        description: "PRM | SRM | ERM | HIM, or a list of them (one drawn per training mask)"
        anyOf:
          - {enum: [PRM, SRM, ERM, HIM]}
          - {type: array, minItems: 1, uniqueItems: true, items: {enum: [PRM, SRM, ERM, HIM]}}
      checkpoint_every: {type: integer, minimum: 1}
      max_panoramas: {type: [integer, "null"], minimum: 1}
  generate:
    type: object
    additionalProperties: false
    required: [splits, max_per_scan, job_per, steps, guidance_scale, batch_size, group_size, frame, keep, canvas,
               loop_closure, paste_back, mask_strategy, schedulers, sets, extra_sets]
    description: environment generation (inpainting and outpainting settings)
    properties:
      splits:
        type: array
        minItems: 1
        items: {enum: [train, val_unseen, test]}
      max_per_scan: {type: [integer, "null"], minimum: 1}
      job_per: {enum: [scan, set], description: "scan: one job per (set, scan); set: one job per set"}
      steps: {type: integer, minimum: 1}
      guidance_scale: {type: number, minimum: 0}
      batch_size: {type: integer, minimum: 1}
      group_size: {type: integer, minimum: 1}
      frame:
        type: [array, "null"]
        items: {type: integer, minimum: 8, multipleOf: 8}
        minItems: 2
        maxItems: 2
        description: "[width, height] the pipelines draw at (multiples of 8, the VAE's factor), or null: the views' size"
      keep: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      canvas: &canvas {enum: [reproject, shift], description: "outpainting canvases: reproject (into the target camera) or shift (PanoGen's: the source moved by the kept share, the rest white)"}
      loop_closure: {type: boolean}
      paste_back: {type: boolean}
      mask_strategy: {enum: [PRM, SRM, ERM, HIM]}
      schedulers: &schedulers
        type: object
        additionalProperties: false
        description: "per model kind, a diffusers scheduler class (e.g. EulerDiscreteScheduler) built from the model's scheduler config, or null: the model's own"
        properties:
          text2img: {type: [string, "null"]}
          inpaint: {type: [string, "null"]}
      sets: &sets
        type: object
        minProperties: 1
        propertyNames: {pattern: "^[A-Za-z0-9]+$", not: {const: original}}
        description: "environment sets by name (letters and digits): {setting: inpaint|outpaint, adapters: bool, label, and the generate keys it sets itself: mask_strategy, canvas, loop_closure, paste_back, schedulers, models}"
        additionalProperties:
          type: object
          additionalProperties: false
          required: [setting]
          if: {properties: {setting: {enum: [inpaint, outpaint]}}}
          then: {required: [adapters]}
          properties:
            setting: {enum: [inpaint, outpaint, restyle, shuffle], description: "inpaint | outpaint (the diffusion models; adapters required) | restyle | shuffle (the controls: setting and label only)"}
            adapters: {type: boolean}
            mask_strategy: {enum: [PRM, SRM, ERM, HIM]}
            canvas: *canvas
            loop_closure: {type: boolean}
            paste_back: {type: boolean}
            schedulers: *schedulers
            models:
              type: object
              additionalProperties: false
              description: "the set's own base models (a diffusers folder or id per kind) in place of diffusion.text2img / diffusion.inpaint"
              properties:
                text2img: {type: string}
                inpaint: {type: string}
            label: {type: string, description: "its row name in the tables, e.g. PanoGen++ inpainting"}
      extra_sets:
        <<: *sets
        minProperties: 0
        description: "sets in no table, built when a target names them; the layout of generate.sets"
  world:
    type: [object, "null"]
    description: the procedural Matterport3D-format world of the embedded default (null for real data under data_dir)
    additionalProperties: false
    required: [houses, viewpoints, two_floor_prob, room_finishes, split, families, skybox, episodes, r4r]
    properties:
      houses:
        type: object
        additionalProperties: false
        required: [train, val_unseen, test]
        description: number of houses per split (val_seen reuses the training houses)
        properties:
          train: {type: integer, minimum: 1, description: integer >= 1}
          val_unseen: {type: integer, minimum: 1, description: integer >= 1}
          test: {type: integer, minimum: 1, description: integer >= 1}
      viewpoints:
        type: array
        items: {type: integer, minimum: 4}
        minItems: 2
        maxItems: 2
        description: "[min, max] viewpoints per house"
      two_floor_prob:
        type: number
        minimum: 0
        maximum: 1
        description: probability that a house has two floors joined by stairs (number in [0, 1])
      room_finishes:
        type: boolean
        description: "walls and floors finished by room type (tiled kitchens and bathrooms, carpeted bedrooms...); false: the house's walls everywhere"
      split:
        enum: [house, style]
        description: "house: R2R's protocol, one population (families.all) dealt to the splits at random; style: training houses from families.train, the others from families.heldout"
      families:
        type: object
        additionalProperties: false
        required: [all, train, heldout]
        description: "style families: the population (all, split: house) or training and held-out houses' (split: style)"
        properties:
          all: &families
            type: array
            minItems: 1
            items: {enum: [warm, classic, rustic, modern, pastel, industrial]}
            description: list of style families (warm, classic, rustic, modern, pastel, industrial)
          train: *families
          heldout: *families
      skybox:
        type: object
        additionalProperties: false
        required: [size, supersample, jpeg_quality, small]
        properties:
          size: {type: integer, minimum: 16, description: "face size in pixels (Matterport3D: 1024)"}
          supersample: {type: integer, minimum: 1, maximum: 4, description: integer 1-4}
          jpeg_quality: {type: integer, minimum: 50, maximum: 100, description: integer 50-100}
          small: {type: boolean, description: "also write {pano}_skybox_small.jpg"}
      episodes:
        type: object
        additionalProperties: false
        required: [train, val_seen, val_unseen, test]
        description: R2R paths per house and split
        properties:
          train: {type: integer, minimum: 1}
          val_seen: {type: integer, minimum: 1}
          val_unseen: {type: integer, minimum: 1}
          test: {type: integer, minimum: 1}
      r4r:
        type: object
        additionalProperties: false
        required: [threshold, max_paths]
        properties:
          threshold: {type: number, exclusiveMinimum: 0, description: "metres between the joined paths' end and start"}
          max_paths: {type: integer, minimum: 1, description: joined paths kept per split (a seeded sample)}
  features:
    type: object
    additionalProperties: false
    required: [encoder, pre_projection, crops, logits, logits_model, prompt, zero_shot_classes, batch_size, device, dtype]
    description: view features for the agent (rules/features.smk)
    properties:
      encoder: {type: string, description: "transformers CLIPModel folder or id (real: openai/clip-vit-base-patch16)"}
      pre_projection: {type: boolean, description: "true: pooled vision features instead of the projected embedding"}
      crops: {enum: [1, 3], description: "1: CLIP's centre crop; 3: the mean over left, centre and right crops (the whole view, 3x the encoding)"}
      logits: {enum: [zero_shot, imagenet, none], description: "zero_shot, imagenet or none"}
      logits_model: {type: [string, "null"], description: "ImageNet classifier folder or id (needed by logits: imagenet)"}
      prompt: {type: string}
      zero_shot_classes:
        type: object
        additionalProperties: {type: string}
        description: "logits zero_shot: class -> what its prompt names after `prompt` (e.g. stairs: a staircase)"
      batch_size: {type: integer, minimum: 1}
      device: {type: string, description: "cpu, cuda, cuda:0, ..."}
      dtype: {enum: [float32, bfloat16, float16]}
  quality:
    type: object
    additionalProperties: false
    required: [n_views, extractor, inception_weights, kid_subsets, kid_subset_size, fid_bootstrap, difference_resamples,
               difference_level, room_probe]
    description: quality of the generated environments (rules/quality.smk, Table 6)
    properties:
      n_views: {type: [integer, "null"], minimum: 2, description: "views sampled per set (paper: 10000); null: all"}
      extractor: {enum: [auto, inception, encoder], description: "auto, inception or encoder"}
      inception_weights: {type: [string, "null"], description: "path of pytorch-fid's pt_inception-2015-12-05-6726825d.pth"}
      kid_subsets: {type: integer, minimum: 1}
      kid_subset_size: {type: integer, minimum: 2}
      fid_bootstrap: {type: integer, minimum: 0, description: "bootstrap resamples of the panoramas for FID_std; 0: none"}
      difference_resamples: {type: integer, minimum: 0, description: "paired bootstrap draws of the FID differences between sets; 0: none"}
      difference_level: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, description: "their interval's level, e.g. 0.95"}
      room_probe:
        type: object
        additionalProperties: false
        required: [l2, steps]
        description: "room_acc: a softmax-regression room-type probe on the encoder embeddings, cross-fitted by house"
        properties:
          l2: {type: number, minimum: 0, description: "L2 penalty on the probe's weights"}
          steps: {type: integer, minimum: 1, description: "L-BFGS iterations"}
  experiments:
    type: object
    additionalProperties: false
    required: [seeds, replace_prob, augment, extra_rows, pretrain_with_generated, bootstrap, paper_effect, study_tables,
               ablations]
    description: the result tables (panogenpp/experiments.py, rules/agent.smk)
    properties:
      seeds: {type: array, minItems: 1, uniqueItems: true, items: {type: integer, minimum: 0}, description: "agent seeds; tables show mean ± std over them"}
      replace_prob: {type: number, minimum: 0, maximum: 1, description: "p of the main rows: a viewpoint's features replaced by the generated set's"}
      augment:
        type: object
        description: "a generated set's own fine-tuning augmentation, by set name: where it differs from agent.finetune's"
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            replace_prob: {type: number, minimum: 0, maximum: 1, description: "its p (the main rows' is experiments.replace_prob)"}
            replace_candidates: {type: boolean, description: "the candidates' view features replaced too"}
            keep_per_episode: {type: boolean, description: "one draw per episode, not per observation"}
      extra_rows:
        type: array
        uniqueItems: true
        items: {type: string}
        description: "sets of generate.extra_sets that are rows of the main tables (after generate.sets') and of Table 6"
      pretrain_with_generated: {type: boolean, description: "pre-train on the generated set too (Algorithm 2), not only fine-tune"}
      bootstrap:
        type: object
        additionalProperties: false
        required: [resamples, level]
        description: the paired bootstrap of the tables' differences between rows
        properties:
          resamples: {type: integer, minimum: 100, description: "bootstrap draws (seeds and episodes resampled)"}
          level: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, description: "interval level, e.g. 0.95"}
      paper_effect: {type: number, exclusiveMinimum: 0, description: "the paper's R2R SR gain in points (+2)"}
      study_tables:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [r2r_table, r4r_table, cvdn_table, reverie_table, ablation_replace, ablation_mask, ablation_panoramas,
                       ablation_rank, fid_table]}
        description: "the tables the study target builds ({results}/{table}.csv)"
      ablations:
        type: object
        additionalProperties: false
        required: [set, mask_set, replace_prob, mask_strategy, max_panoramas, rank]
        properties:
          set: {type: string, description: "the adapted set that the replace-ratio, panorama and rank ablations vary"}
          mask_set: {type: string, description: "the inpainting set that the mask ablation varies"}
          replace_prob: {type: array, minItems: 1, items: {type: number, minimum: 0, maximum: 1}, description: "Table 3"}
          mask_strategy: {type: array, minItems: 1, uniqueItems: true, items: {enum: [PRM, SRM, ERM, HIM]}, description: "Table 4"}
          max_panoramas: {type: array, minItems: 1, uniqueItems: true, items: {type: integer, minimum: 1}, description: "Table 5: panoramas the adapters train on"}
          rank: {type: array, minItems: 1, uniqueItems: true, items: {type: integer, minimum: 1}, description: "Figure 6: LoRA rank"}
  agent:
    type: object
    additionalProperties: false
    required: [threads, device, max_objects, tokenizer, model, pretrain, finetune]
    description: the DUET agent (panogenpp/agent, rules/agent.smk)
    properties:
      threads: {type: integer, minimum: 1}
      device: {type: string, description: "cpu, cuda, cuda:0, ..."}
      max_objects: {type: integer, minimum: 1, description: "REVERIE: the agent sees at most this many objects per viewpoint, the first in the object file's order (DUET's --max_objects 20)"}
      tokenizer:
        type: object
        additionalProperties: false
        required: [name, vocab_size, min_frequency, max_length]
        properties:
          name: {type: [string, "null"], description: "tokenizer id or folder (real: bert-base-uncased); null: WordPiece trained on R2R_train"}
          vocab_size: {type: integer, minimum: 10}
          min_frequency: {type: integer, minimum: 1, description: "a word enters the trained vocabulary from this many occurrences"}
          max_length: {type: integer, minimum: 8}
      model:
        type: object
        additionalProperties: false
        required: [hidden, heads, ffn, text_layers, pano_layers, cross_layers, dropout, max_text, max_steps, bert_init, lxmert_init]
        properties:
          hidden: {type: integer, minimum: 8}
          heads: {type: integer, minimum: 1}
          ffn: {type: integer, minimum: 1, description: "feed-forward width of the panorama and cross-modal layers (DUET: 4 x hidden)"}
          text_layers: {type: integer, minimum: 1}
          pano_layers: {type: integer, minimum: 1}
          cross_layers: {type: integer, minimum: 1}
          dropout: {type: number, minimum: 0, maximum: 1, description: "hidden and attention dropout in pre-training and fine-tuning (DUET: bert-base-uncased's 0.1)"}
          max_text: {type: integer, minimum: 8}
          max_steps: {type: integer, minimum: 1, description: "the step embeddings' range (at least finetune.max_steps)"}
          bert_init: {type: [string, "null"], description: "BERT folder or id for the text encoder (hidden must match)"}
          lxmert_init: {type: [string, "null"], description: "LXMERT folder or id for the text encoder and the cross-modal layers, as DUET's pre-training (bert_init null then)"}
      pretrain:
        type: object
        additionalProperties: false
        required: [iterations, batch_size, lr, lr_schedule, warmup, weight_decay, grad_clip, betas, tasks, sap_samples, sap_off_path, mrm_whole_path, extra_instructions, generated_prob, replace_candidates, checkpoint_every, stop_after]
        properties:
          iterations: {type: integer, minimum: 1}
          batch_size: {type: integer, minimum: 1}
          lr: {type: number, exclusiveMinimum: 0}
          lr_schedule: {enum: [constant, linear], description: "after the warm-up: constant, or linear decay to 0 at the last iteration (DUET's pre-training)"}
          warmup: {type: integer, minimum: 0, description: "iterations of linear warm-up from 0 (DUET's pre-training: 10,000)"}
          weight_decay: {type: number, minimum: 0, description: "AdamW's; biases and the BERT-style LayerNorms exempt, as DUET's pretrain_src/optim/misc.py"}
          grad_clip: {type: number, exclusiveMinimum: 0}
          betas: {type: array, minItems: 2, maxItems: 2, items: {type: number, minimum: 0, exclusiveMaximum: 1}, description: "AdamW's betas (DUET's pre-training: 0.9, 0.98)"}
          tasks:
            type: object
            additionalProperties: false
            required: [mlm, mrm, sap, og]
            description: "sampling weights of the pre-training tasks (og, object grounding: REVERIE's agents only)"
            properties:
              mlm: {type: number, minimum: 0}
              mrm: {type: number, minimum: 0}
              sap: {type: number, minimum: 0}
              og: {type: number, minimum: 0}
          sap_samples:
            type: object
            additionalProperties: false
            required: [full, prefix, off_path]
            description: "ratios of SAP's samples: the whole path, a prefix of it, a walk off it (DUET: 0.2, 0.4, 0.4)"
            properties:
              full: {type: number, minimum: 0}
              prefix: {type: number, minimum: 0}
              off_path: {type: number, minimum: 0}
          sap_off_path:
            type: object
            additionalProperties: false
            required: [r2r, reverie]
            description: "what an off_path draw is in the R2R and the REVERIE pre-training: prefix (DUET's R2RTextPathData) or walk, the shortest walk to a viewpoint off the path (DUET's ReverieTextPathData)"
            properties:
              r2r: {enum: [prefix, walk]}
              reverie: {enum: [prefix, walk]}
          mrm_whole_path:
            type: object
            additionalProperties: false
            required: [r2r, reverie]
            description: "the share of MRM samples on the whole path, the rest on a prefix ending at a node of path[:-1] (DUET's MrcDataset end_vp_pos_ratio: R2R 0.2, REVERIE 1)"
            properties:
              r2r: {type: number, minimum: 0, maximum: 1}
              reverie: {type: number, minimum: 0, maximum: 1}
          extra_instructions: {type: array, items: {type: string}, description: "JSON Lines files in DUET's pre-training layout (instr_id, scan, path, heading, instr_encoding) added to R2R's pre-training, e.g. PREVALENT's R2R_prevalent_aug_train_enc.jsonl (DUET's r2r_pretrain.json)"}
          generated_prob: {type: number, minimum: 0, maximum: 1, description: "a batch's features from the generated set"}
          replace_candidates: {type: boolean}
          checkpoint_every: {type: integer, minimum: 1}
          stop_after: {type: [integer, "null"], minimum: 1, description: "end at a checkpoint after N iterations (a rerun resumes)"}
      finetune:
        type: object
        additionalProperties: false
        required: [iterations, batch_size, lr, lr_schedule, warmup, weight_decay, grad_clip, betas, lambda_tf, lambda_sample, feat_dropout, max_steps, eval_every, eval_batch_size, val_splits, keep_per_episode, ndh_navigator_path, reverie_multi_endpoints, replace_candidates, stop_after]
        properties:
          iterations: {type: integer, minimum: 1}
          batch_size: {type: integer, minimum: 1}
          lr: {type: number, exclusiveMinimum: 0}
          lr_schedule: {enum: [constant, linear]}
          warmup: {type: integer, minimum: 0}
          weight_decay: {type: number, minimum: 0}
          grad_clip: {type: number, exclusiveMinimum: 0, description: "DUET's fine-tuning: 40"}
          betas: {type: array, minItems: 2, maxItems: 2, items: {type: number, minimum: 0, exclusiveMaximum: 1}, description: "AdamW's betas (DUET's fine-tuning: torch's 0.9, 0.999)"}
          lambda_tf: {type: number, minimum: 0, description: "weight of teacher forcing beside the pseudo interactive demonstrator"}
          lambda_sample: {type: number, minimum: 0, description: "weight of the sampled rollout (the pseudo interactive demonstrator); 0: teacher forcing alone"}
          feat_dropout: {type: number, minimum: 0, exclusiveMaximum: 1, description: "dropout on the view features in fine-tuning rollouts (DUET: 0.4)"}
          max_steps: {type: integer, minimum: 1, description: "DUET's max_action_len: decisions per episode, the last a forced stop (at most max_steps - 1 moves)"}
          eval_every: {type: integer, minimum: 1}
          eval_batch_size: {type: integer, minimum: 1}
          val_splits: {type: array, minItems: 1, uniqueItems: true, items: {enum: [val_seen, val_unseen]},
                       description: "the splits validated every eval_every iterations (the curves; the best checkpoint by val_unseen where it is one)"}
          keep_per_episode: {type: boolean, description: "one replacement draw per episode instead of per step"}
          ndh_navigator_path: {type: number, minimum: 0, maximum: 1, description: "CVDN: the chance the teacher follows the navigator's own path on from the start (PanoGen's --use_player_path: 0.5), else the shortest path to a random end viewpoint"}
          reverie_multi_endpoints: {type: boolean, description: "REVERIE: each iteration the teacher heads to a random viewpoint that sees the target (DUET's --multi_endpoints), else to the annotated path's end"}
          replace_candidates: {type: boolean, description: "candidate views follow the replacement too"}
          stop_after: {type: [integer, "null"], minimum: 1}
