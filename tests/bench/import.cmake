# Specimen import (200,000 rows) and list paging through the API: build/tests/bench/bench_import [ROWS]
add_executable(bench_import import_bench.cpp)
target_include_directories(bench_import PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(bench_import PRIVATE METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bench_import PRIVATE metabench_api PkgConfig::HTTPLIB)
