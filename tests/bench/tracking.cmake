# Benchmarks of this area.
add_executable(tracking_bench tracking/tracking_bench.cpp)
target_include_directories(tracking_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(tracking_bench PRIVATE metabench_drivers metabench_analysis metabench_sim opencv_videoio)
