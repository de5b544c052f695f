# Overlay for any sweep experiment: budgets as a fraction of the uncompressed
# map's point bytes, on top of its fixed bytes (image table, metadata: ~22 KB
# here), instead of the whole map. On these tiny scenes (5-8K points, 1-1.5 MB)
# the fixed bytes alone exceed 0.5-1.5% of the whole map, so `compress` refuses
# those budgets with the default basis. Switching basis reruns the sweep variants
# in place (same paths). Run from the repository root, e.g.
#   .venv/bin/snakemake --configfile experiments/fountain.yaml experiments/points-basis.yaml --cores 2 --keep-going
sweep:
  budget_basis: points
