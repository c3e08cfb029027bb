$schema: "https://json-schema.org/draft/2020-12/schema"
title: panogenpp workflow configuration
type: object
additionalProperties: false
required: [seed, data_dir, results_dir, world]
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
  world:
    type: object
    description: the procedural Matterport3D-format world of the embedded default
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
