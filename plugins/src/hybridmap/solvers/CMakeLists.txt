# Minimal absolute-pose solvers (PoseLib style: one solver per file pair).
hybridmap_add_library(solvers
  SOURCES p3p.cc p4pf.cc p4pf_closed_form.cc p4pf_minimal.cc p6p_dlt.cc sturm.cc
  PUBLIC_LINK Eigen3::Eigen)
hybridmap_add_test(solvers_test LINK hybridmap::solvers hybridmap::problem_generator)
hybridmap_add_test(p4pf_minimal_test LINK hybridmap::solvers hybridmap::problem_generator)
