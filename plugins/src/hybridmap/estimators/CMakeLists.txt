# Absolute-pose estimation: solvers inside RANSAC, Levenberg-Marquardt pose
# refinement; the query camera model the estimators normalise pixels with.
hybridmap_add_library(estimators
  SOURCES absolute_pose.cc pose_refinement.cc query_camera.cc
  PUBLIC_LINK hybridmap::solvers hybridmap::ransac Eigen3::Eigen)
hybridmap_add_test(pose_refinement_test LINK hybridmap::estimators hybridmap::problem_generator)
