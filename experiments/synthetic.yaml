# Compression sweep on the rendered synthetic scene of config.yaml (exact
# ground truth, no download). Run from the repository root:
#   .venv/bin/snakemake --configfile experiments/synthetic.yaml --cores 2 --keep-going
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
  size: 500

sweep:
  methods: [hybrid, kcd, kcover, random]
  budgets: [0.005, 0.01, 0.015, 0.03, 0.05]
  ablation_budget: 0.03
  picture_budget: 0.03

compression:        # as config.yaml, so results/synthetic/map.h5 is shared with `make run`
  method: hybrid
  budget: 0.1
