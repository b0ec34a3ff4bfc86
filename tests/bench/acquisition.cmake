# Acquisition path, storage ingest, stop latency, memory: build/tests/bench/bench_acquisition
add_executable(bench_acquisition bench_acquisition.cpp)
target_link_libraries(bench_acquisition PRIVATE metabench_daemon)
