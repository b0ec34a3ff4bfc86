# daemon: bench ownership, run engine, safety supervisor, storage, HTTP API; metabenchd and the metabench CLI.
add_library(metabench_daemon
  placeholder.cpp
)
target_include_directories(metabench_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_daemon PUBLIC metabench_drivers metabench_analysis metabench_sim metabench_config
  SQLite::SQLite3 nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)

add_executable(metabench
  cli/main.cpp
  cli/cmd_sim_spring.cpp
  cli/cmd_sim_mechanism.cpp
  cli/cmd_track.cpp
  cli/cmd_device.cpp
  cli/cmd_daemon.cpp
)
target_link_libraries(metabench PRIVATE metabench_daemon CLI11::CLI11 PkgConfig::HTTPLIB)

add_executable(metabenchd metabenchd.cpp)
target_link_libraries(metabenchd PRIVATE metabench_daemon CLI11::CLI11 PkgConfig::HTTPLIB)
