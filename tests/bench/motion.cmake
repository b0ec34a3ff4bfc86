# Mechanism motion run: wall time and the shares of solving, rendering and tracking: build/tests/bench/bench_motion
add_executable(bench_motion motion_bench.cpp)
target_link_libraries(bench_motion PRIVATE metabench_daemon opencv_calib3d)
target_compile_definitions(bench_motion PRIVATE METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
