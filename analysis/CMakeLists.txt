# analysis: pure functions over recorded data (curve features, energies, cycle metrics, tracking, fits, plots).
add_library(metabench_analysis
  placeholder.cpp
)
target_include_directories(metabench_analysis PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_analysis PUBLIC metabench_sim Eigen3::Eigen)
include(spring/sources.cmake)
include(report/sources.cmake)
include(tracking/sources.cmake)
include(cycles/sources.cmake)
include(recording/sources.cmake)
include(fold/sources.cmake)
include(calibration/sources.cmake)
