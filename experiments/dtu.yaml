# Compression sweep on ../shared/data/dtu-scan37 (table-top object, 49 photos
# 1600x1200, ~0.5-1 m). SfM at full size takes ~9 minutes on 2 cores; images
# are downscaled to 1000 px (longer side), which keeps about 4 minutes.
# Every third image (names[2::3], experiments/dtu-queries.txt) is a query.
# Run from the repository root:
#   .venv/bin/snakemake --configfile experiments/dtu.yaml --cores 2 --keep-going
scenes:
  dtu:
    images: ../shared/data/dtu-scan37/images
    queries: experiments/dtu-queries.txt
    intrinsics: ../shared/data/dtu-scan37/gt/intrinsics.txt
    reference_poses: ../shared/data/dtu-scan37/gt/poses.txt
    ground_truth: ../shared/data/dtu-scan37/gt/poses.txt

sfm:
  max_image_size: 1000
  matcher: exhaustive

evaluation:
  # object scale (~1 m): centimetre thresholds
  thresholds: [[0.005, 1], [0.01, 2], [0.05, 5]]

sweep:
  methods: [hybrid, kcd, kcover, random]
  budgets: [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1]
  ablation_budget: 0.03
  picture_budget: 0.03
