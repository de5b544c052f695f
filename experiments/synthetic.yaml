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

sweep:
  methods: [hybrid, kcd, kcover, random]
  budgets: [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1]
  ablation_budget: 0.03
  picture_budget: 0.03
