# Benchmarks of this area.
add_executable(bench_mechanism mechanism_bench.cpp)
target_include_directories(bench_mechanism PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_mechanism PRIVATE metabench_sim benchmark::benchmark)
