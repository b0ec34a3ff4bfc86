# API latency under idle / half-sent connections: build/tests/bench/bench_api_load [idle] [half] [trials]
add_executable(bench_api_load api_load.cpp)
target_include_directories(bench_api_load PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bench_api_load PRIVATE PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(bench_api_load PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(bench_api_load metabenchd)
