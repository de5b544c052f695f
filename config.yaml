# Embedded default: one synthetic scene rendered by the workflow itself
# (no download), mapped with COLMAP and aligned to its exact ground truth.
# Every key and its default is documented in schemas/config.schema.yaml.
scenes:
  synthetic:
    synthetic:
      num_mapping: 12
      num_queries: 4
      width: 640
      height: 480

sfm:
  max_image_size: 1600
  matcher: exhaustive

vocabulary:
  size: 500          # ~5K points: about one word per 10 points

compression:
  method: hybrid
  budget: 0.1
