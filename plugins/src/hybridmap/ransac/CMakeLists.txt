# RANSAC, samplers and support measurers (COLMAP's optim/ransac.h).
hybridmap_add_library(ransac
  SOURCES ransac_components.cc)
# The test drives RANSAC with the absolute-pose estimator of the layer above.
hybridmap_add_test(ransac_test
  LINK hybridmap::ransac hybridmap::estimators hybridmap::problem_generator)
