# One library per module, lowest layer first (plugins/README.md):
# util -> io -> solvers, ransac -> estimators -> retrieval -> scene
#      -> compression -> localization -> stages
foreach(module util io solvers ransac estimators retrieval scene compression
               localization stages testing)
  add_subdirectory(${module})
endforeach()
