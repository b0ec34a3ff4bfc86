# sim: cell models (springs, mechanisms, fold cells), the simulated world and the simulated camera renderer.
add_library(metabench_sim
  clock.cpp
  params.cpp
  world.cpp
)
target_include_directories(metabench_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_sim PUBLIC Eigen3::Eigen PkgConfig::IPOPT Threads::Threads metabench_config)
# Each component lists its own sources.
include(spring/sources.cmake)
include(fold/sources.cmake)
include(mechanism/sources.cmake)
include(camera/sources.cmake)
include(cells/sources.cmake)
include(stop/sources.cmake)
