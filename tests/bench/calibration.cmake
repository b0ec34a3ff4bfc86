# Calibration fit: 20 spring runs of 5,000 samples each, four parameters: build/tests/bench/bench_calibration
add_executable(bench_calibration calibration_bench.cpp)
target_include_directories(bench_calibration PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_calibration PRIVATE metabench_analysis)
