# Samples replicated into a throwaway PostgreSQL 15 with COPY: build/tests/bench/bench_lab [SAMPLES]
add_executable(bench_lab lab_bench.cpp)
target_include_directories(bench_lab PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_lab PRIVATE metabench_daemon)
