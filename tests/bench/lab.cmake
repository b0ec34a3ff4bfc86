# Samples replicated into a throwaway PostgreSQL 15 with COPY: build/tests/bench/bench_lab [SAMPLES]
add_executable(bench_lab lab_bench.cpp)
target_include_directories(bench_lab PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_lab PRIVATE metabench_daemon)
# Replication under load (5 kHz lag, 20 benches at once, catch-up after an outage):
# build/tests/bench/bench_lab_load rate|benches|outage [options]
add_executable(bench_lab_load lab_load.cpp)
target_include_directories(bench_lab_load PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_lab_load PRIVATE metabench_daemon)
