# Absolute-pose estimation: solvers inside RANSAC, Ceres refinement; the query
# camera model the estimators normalise pixels with.
hybridmap_add_library(estimators
  SOURCES absolute_pose.cc query_camera.cc
  PUBLIC_LINK hybridmap::solvers hybridmap::ransac Eigen3::Eigen Ceres::ceres)
