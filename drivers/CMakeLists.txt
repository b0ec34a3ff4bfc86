# drivers: device contracts, transports (the only code that includes libserialport, libmodbus, hidapi),
# real and simulated drivers, and the registry.
add_library(metabench_drivers
  device.cpp
  registry.cpp
  sim/sim_gauge.cpp
  sim/sim_stage.cpp
)
target_include_directories(metabench_drivers PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_drivers PUBLIC metabench_sim metabench_config opencv_core Threads::Threads)
# Hardware drivers and transports list their own sources.
include(hardware.cmake)
include(camera/sources.cmake)
