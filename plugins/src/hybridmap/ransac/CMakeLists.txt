# RANSAC, samplers and support measurers (COLMAP's optim/ransac.h).
hybridmap_add_library(ransac
  SOURCES sampler.cc support_measurer.cc)
# The test drives RANSAC with the absolute-pose estimator of the layer above.
hybridmap_add_test(ransac_test
  LINK hybridmap::ransac hybridmap::estimators hybridmap::problem_generator)
