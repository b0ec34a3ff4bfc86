# Durability cycling throughput, database growth, memory and resume time: build/tests/bench/bench_durability
add_executable(bench_durability durability_bench.cpp)
target_link_libraries(bench_durability PRIVATE metabench_daemon)
