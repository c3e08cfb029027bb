$schema: "https://json-schema.org/draft/2020-12/schema"
title: panogenpp workflow configuration
type: object
additionalProperties: false
required: [seed, data_dir, results_dir, work_dir, views, panoramas, captions, diffusion, adapt, generate]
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
    required: [backend, model, prompt, batch_size, dtype, device, max_new_tokens, splits]
    properties:
      backend: {enum: [world, blip2], description: world or blip2}
      model: {type: string, description: "model id or local folder for blip2 (e.g. Salesforce/blip2-flan-t5-xxl)"}
      prompt: {type: string}
      batch_size: {type: integer, minimum: 1}
      dtype: {enum: [float32, bfloat16, float16]}
      device: {type: string, description: "cpu, cuda, cuda:0, ..."}
      max_new_tokens: {type: integer, minimum: 1}
      splits:
        type: array
        minItems: 1
        items: {enum: [train, val_unseen, test]}
        description: splits whose scans are captioned
  diffusion:
    type: object
    additionalProperties: false
    required: [text2img, inpaint, device, dtype, attention]
    description: the base text-to-image and inpainting models
    properties:
      text2img: {type: string, description: "diffusers folder or model id (real: stabilityai/stable-diffusion-2-1-base)"}
      inpaint: {type: string, description: "diffusers folder or model id (real: stabilityai/stable-diffusion-2-inpainting)"}
      device: {type: string, description: "cpu, cuda, cuda:0, ..."}
      dtype: {enum: [float32, bfloat16, float16]}
      attention: {enum: [sdpa, slicing, xformers]}
  adapt:
    type: object
    additionalProperties: false
    required: [rank, alpha, dropout, text_encoder, lr, weight_decay, batch_size, grad_accum, steps, resolution,
               mixed_precision, gradient_checkpointing, min_snr_gamma, mask_strategy, checkpoint_every, max_panoramas]
    description: LoRA domain adaptation (Algorithm 1)
    properties:
      rank: {type: integer, minimum: 1}
      alpha: {type: number, exclusiveMinimum: 0}
      dropout: {type: number, minimum: 0, maximum: 1}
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
      mask_strategy: {enum: [PRM, SRM, ERM, HIM]}
      checkpoint_every: {type: integer, minimum: 1}
      max_panoramas: {type: [integer, "null"], minimum: 1}
  generate:
    type: object
    additionalProperties: false
    required: [splits, max_per_scan, steps, guidance_scale, batch_size, group_size, keep, loop_closure, paste_back,
               mask_strategy, sets]
    description: environment generation (inpainting and outpainting settings)
    properties:
      splits:
        type: array
        minItems: 1
        items: {enum: [train, val_unseen, test]}
      max_per_scan: {type: [integer, "null"], minimum: 1}
      steps: {type: integer, minimum: 1}
      guidance_scale: {type: number, minimum: 0}
      batch_size: {type: integer, minimum: 1}
      group_size: {type: integer, minimum: 1}
      keep: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      loop_closure: {type: boolean}
      paste_back: {type: boolean}
      mask_strategy: {enum: [PRM, SRM, ERM, HIM]}
      sets:
        type: object
        minProperties: 1
        propertyNames: {pattern: "^[A-Za-z0-9]+$", not: {const: original}}
        description: "environment sets by name (letters and digits): {setting: inpaint|outpaint, adapters: bool, mask_strategy?}"
        additionalProperties:
          type: object
          additionalProperties: false
          required: [setting, adapters]
          properties:
            setting: {enum: [inpaint, outpaint]}
            adapters: {type: boolean}
            mask_strategy: {enum: [PRM, SRM, ERM, HIM]}
  world:
    type: object
    description: the procedural Matterport3D-format world of the embedded default (absent for real data)
    additionalProperties: false
    required: [houses, viewpoints, two_floor_prob, families, skybox, episodes, r4r]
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
      families:
        type: object
        additionalProperties: false
        required: [train, heldout]
        description: style families of training and held-out houses
        properties:
          train: &families
            type: array
            minItems: 1
            items: {enum: [warm, classic, rustic, modern, pastel, industrial]}
            description: list of style families (warm, classic, rustic, modern, pastel, industrial)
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
