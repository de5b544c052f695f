# Compression sweep on ../shared/data/strecha-fountain-P11 (fountain and facade, 11 photos 1536x1024).
# Every third image (names[2::3] of the sorted names, experiments/fountain-queries.txt)
# is held out as a query; the rest is mapped. Paths are relative to the working
# directory: run from the repository root.
#   .venv/bin/snakemake --configfile experiments/fountain.yaml --cores 2 --keep-going
#   .venv/bin/snakemake --configfile experiments/fountain.yaml --report report-fountain.html
scenes:
  fountain:
    images: ../shared/data/strecha-fountain-P11/images
    queries: experiments/fountain-queries.txt
    intrinsics: ../shared/data/strecha-fountain-P11/gt/intrinsics.txt
    reference_poses: ../shared/data/strecha-fountain-P11/gt/poses.txt
    ground_truth: ../shared/data/strecha-fountain-P11/gt/poses.txt

sfm:
  max_image_size: 1600
  matcher: exhaustive

sweep:
  methods: [hybrid, kcd, kcover, random]
  budgets: [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1]
  ablation_budget: 0.03
  picture_budget: 0.03
