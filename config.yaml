# Embedded default: one synthetic scene rendered by the workflow itself
# (no download), mapped with COLMAP and aligned to its exact ground truth.
# Everything else is the schema's defaults (schemas/config.schema.yaml): the
# shared vocabulary with its size rule, hybrid compression at 1.5%.
scenes:
  synthetic:
    synthetic:
      num_mapping: 12
      num_queries: 4
      width: 640
      height: 480

sfm:
  max_image_size: 1600
