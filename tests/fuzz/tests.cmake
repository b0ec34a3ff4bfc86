# libFuzzer targets for the parsers of outside input other than the serial protocols (those are in
# drivers/tests.cmake): config files, mechanism files, specimen CSVs, API request bodies, dataset files. See
# README.md here.
if(METABENCH_FUZZ)
  metabench_fuzz(config fuzz/fuzz_config.cpp
    ${PROJECT_SOURCE_DIR}/config/section.cpp ${PROJECT_SOURCE_DIR}/config/bench_config.cpp)
  target_link_libraries(fuzz_config PRIVATE tomlplusplus::tomlplusplus)

  metabench_fuzz(mechanism fuzz/fuzz_mechanism.cpp
    ${PROJECT_SOURCE_DIR}/sim/mechanism/mechanism.cpp
    ${PROJECT_SOURCE_DIR}/sim/mechanism/constraint_graph.cpp
    ${PROJECT_SOURCE_DIR}/sim/mechanism/size_bound.cpp)
  target_link_libraries(fuzz_mechanism PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json)

  # The specimen checks go through the cell-type registry, which needs every type's model: the parsers are
  # instrumented, the simulator library is linked as it is.
  set(specimen_check_sources
    ${PROJECT_SOURCE_DIR}/daemon/specimen_import.cpp
    ${PROJECT_SOURCE_DIR}/daemon/request_body.cpp)
  metabench_fuzz(specimen_csv fuzz/fuzz_specimen_csv.cpp ${specimen_check_sources})
  target_link_libraries(fuzz_specimen_csv PRIVATE metabench_sim nlohmann_json::nlohmann_json)

  metabench_fuzz(api_body fuzz/fuzz_api_body.cpp ${specimen_check_sources})
  target_link_libraries(fuzz_api_body PRIVATE metabench_sim nlohmann_json::nlohmann_json)

  metabench_fuzz(dataset fuzz/fuzz_dataset.cpp ${specimen_check_sources}
    ${PROJECT_SOURCE_DIR}/daemon/dataset_import.cpp)
  target_link_libraries(fuzz_dataset PRIVATE metabench_sim nlohmann_json::nlohmann_json)
endif()

# Regression tests for what the fuzzers found; part of the normal suite.
metabench_test(test_fuzz_findings LABEL unit SOURCES fuzz/test_fuzz_findings.cpp LIBS metabench_daemon)
