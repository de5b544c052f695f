# Command line, errors, progress, threads, descriptor types; no I/O.
hybridmap_add_library(util
  SOURCES cli.cc progress.cc threading.cc
  PUBLIC_LINK Eigen3::Eigen Threads::Threads)
