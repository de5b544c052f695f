# Compression sweep on ../shared/data/strecha-entry-P10 (building entrance, 10 photos 1536x1024).
# Every third image (names[2::3] of the sorted names, experiments/entry-queries.txt)
# is held out as a query; the rest is mapped. Paths are relative to the working
# directory: run from the repository root.
#   .venv/bin/snakemake --configfile experiments/entry.yaml --cores 2 --keep-going
#   .venv/bin/snakemake --configfile experiments/entry.yaml --report report-entry.html
scenes:
  entry:
    images: ../shared/data/strecha-entry-P10/images
    queries: experiments/entry-queries.txt
    intrinsics: ../shared/data/strecha-entry-P10/gt/intrinsics.txt
    reference_poses: ../shared/data/strecha-entry-P10/gt/poses.txt
    ground_truth: ../shared/data/strecha-entry-P10/gt/poses.txt

sfm:
  max_image_size: 1600
  matcher: exhaustive

sweep:
  methods: [hybrid, kcd, kcover, random]
  budgets: [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1]
  ablation_budget: 0.03
  picture_budget: 0.03
