# config: the typed TOML loader and validator, bench configs, test methods and the cell library.
add_library(metabench_config
  section.cpp
  bench_config.cpp
)
target_include_directories(metabench_config PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_config PRIVATE tomlplusplus::tomlplusplus)
