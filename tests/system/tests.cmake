metabench_test(test_system LABEL system SOURCES system/test_daemon.cpp LIBS metabench_analysis SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system metabenchd metabench)
metabench_test(test_hardening LABEL system SOURCES system/test_hardening.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_hardening PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_hardening metabenchd metabench)
metabench_test(test_system_input LABEL system SOURCES system/test_input.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_input PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_input metabenchd metabench)
metabench_test(test_system_durability LABEL system SOURCES system/test_durability.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_durability PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_durability metabenchd metabench)
metabench_test(test_system_fold LABEL system SOURCES system/test_fold.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_fold PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_fold metabenchd metabench)
metabench_test(test_system_motion LABEL system SOURCES system/test_motion.cpp LIBS metabench_analysis SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_motion PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_motion metabenchd metabench)
metabench_test(test_system_calibration LABEL system SOURCES system/test_calibration.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_calibration PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_calibration metabenchd metabench)
metabench_test(test_system_fold_calibration LABEL system SOURCES system/test_fold_calibration.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_fold_calibration PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_fold_calibration metabenchd metabench)
metabench_test(test_system_mechanism_calibration LABEL system SOURCES system/test_mechanism_calibration.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_mechanism_calibration PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_mechanism_calibration metabenchd metabench)
# Faults survived (tests/system/README.md): each fault injected into a daemon mid-run, on the simulated bench
# and on emulated serial devices. The shim is preloaded into the daemon for write errors and wall-clock steps.
add_library(metabench_fault_shim MODULE system/fault_shim.cpp)
target_link_libraries(metabench_fault_shim PRIVATE ${CMAKE_DL_LIBS})
metabench_test(test_faults LABEL faults SOURCES system/test_faults.cpp
  LIBS metabench_driver_emulators SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_faults PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  METABENCH_FAULT_SHIM="$<TARGET_FILE:metabench_fault_shim>")
add_dependencies(test_faults metabenchd metabench metabench_fault_shim)
metabench_test(test_system_lab LABEL system SOURCES system/test_lab.cpp LIBS metabench_daemon SQLite::SQLite3 nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(test_system_lab PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_lab metabenchd metabench)
metabench_test(test_system_lab_pull LABEL system SOURCES system/test_lab_pull.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_lab_pull PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_lab_pull metabenchd metabench)
metabench_test(test_system_dashboard LABEL system SOURCES system/test_dashboard.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_dashboard PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_dashboard metabenchd metabench)
metabench_test(test_system_certificates LABEL system SOURCES system/test_certificates.cpp LIBS SQLite::SQLite3 nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
target_compile_definitions(test_system_certificates PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_certificates metabenchd metabench)
metabench_test(test_system_lab_faults LABEL system SOURCES system/test_lab_faults.cpp LIBS metabench_daemon SQLite::SQLite3 nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(test_system_lab_faults PRIVATE METABENCHD_PATH="$<TARGET_FILE:metabenchd>"
  METABENCH_CLI_PATH="$<TARGET_FILE:metabench>" METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_system_lab_faults metabenchd metabench)
