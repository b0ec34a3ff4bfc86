# Benchmarks of the instrument drivers (run by hand; see the figures in drivers/README.md):
#   build/tests/bench/bench_drivers                    parse costs, Modbus TCP poll rate driver vs raw libmodbus
#   build/tests/bench/bench_driver_harness stream 30    Mark-10 AOUT streaming: every line parsed, none lost
#   build/tests/bench/bench_driver_harness stop 50      stop-command latency of every stage driver
add_executable(bench_drivers drivers_bench.cpp)
target_include_directories(bench_drivers PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_drivers PRIVATE metabench_driver_emulators benchmark::benchmark)
if(METABENCH_WITH_MODBUS)
  target_link_libraries(bench_drivers PRIVATE PkgConfig::MODBUS)  # the raw-libmodbus baseline
endif()
add_executable(bench_driver_harness drivers_harness.cpp)
target_include_directories(bench_driver_harness PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_driver_harness PRIVATE metabench_driver_emulators)
