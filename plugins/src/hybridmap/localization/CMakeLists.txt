# Matching and localization of one query against a map: VPS, Active Search,
# the per-query localizer.
hybridmap_add_library(localization
  SOURCES vps_matcher.cc active_search.cc localizer.cc
  PUBLIC_LINK hybridmap::compression hybridmap::estimators hybridmap::retrieval)
hybridmap_add_test(vps_matcher_test LINK hybridmap::localization)
hybridmap_add_test(active_search_test LINK hybridmap::localization hybridmap::testing
                   hybridmap::problem_generator)
hybridmap_add_test(localizer_test LINK hybridmap::stages hybridmap::testing
                   hybridmap::problem_generator)
hybridmap_add_test(synthetic_localization_test LINK hybridmap::stages
                   hybridmap::problem_generator)
