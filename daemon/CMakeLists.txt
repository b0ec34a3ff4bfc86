# daemon: bench ownership, run engine, safety supervisor, storage, HTTP API; metabenchd and the metabench CLI.
add_library(metabench_daemon
  bench.cpp
  capture.cpp
  dataset_import.cpp
  executor.cpp
  plan.cpp
  record_bus.cpp
  recording_import.cpp
  request_body.cpp
  run_motion_report.cpp
  run_state.cpp
  calibration.cpp
  calibration_fold.cpp
  calibration_mechanism.cpp
  calibration_spring.cpp
  calibration_frame.cpp
  calibration_report.cpp
  certificates.cpp
  run_tracks.cpp
  safety.cpp
  service.cpp
  service_queue.cpp
  service_runs.cpp
  lab_service.cpp
  sim_plane.cpp
  specimen_edit.cpp
  specimen_import.cpp
  storage.cpp
  lab/pg.cpp
  lab/lab_schema.cpp
  lab/replicator.cpp
  lab/lab_share.cpp
  lab/lab_fetch.cpp
  lab/lab_view.cpp
  lab/specimen_pull.cpp
  methods/durability_method.cpp
  methods/fold_method.cpp
  methods/frame_method.cpp
  methods/mechanism_cycles.cpp
  methods/methods.cpp
  methods/motion_method.cpp
  methods/spring_method.cpp
  methods/virtual_specimen.cpp
)
target_include_directories(metabench_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_daemon PUBLIC metabench_drivers metabench_analysis metabench_sim metabench_config
  SQLite::SQLite3 nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads PkgConfig::LIBPQ)

# Report pictures from /runs/{id}/report-data: drawn by `metabench report` and on the dashboard's run pages.
add_library(metabench_run_report cli/report_output.cpp)
target_include_directories(metabench_run_report PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_run_report PUBLIC metabench_analysis metabench_sim nlohmann_json::nlohmann_json
  CLI11::CLI11)

# The dashboard (daemon/web, README "Dashboard"): access rules, routes, and its pages embedded in the binary.
set(web_assets ${CMAKE_CURRENT_SOURCE_DIR}/web/index.html ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard.js
  ${CMAKE_CURRENT_SOURCE_DIR}/web/dashboard.css)
string(REPLACE ";" "|" web_asset_list "${web_assets}")
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp "-DFILES=${web_asset_list}"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/web/embed.cmake
  DEPENDS ${web_assets} ${CMAKE_CURRENT_SOURCE_DIR}/web/embed.cmake
  COMMENT "Embedding the dashboard's pages" VERBATIM)
add_library(metabench_web web/access.cpp web/dashboard.cpp ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
target_link_libraries(metabench_web PUBLIC metabench_daemon nlohmann_json::nlohmann_json
  PRIVATE metabench_run_report PkgConfig::HTTPLIB)

# The HTTP layer: its own library so that httplib.h never meets Eigen in one translation unit.
add_library(metabench_api api.cpp)
target_link_libraries(metabench_api PUBLIC metabench_daemon metabench_web PRIVATE PkgConfig::HTTPLIB)

add_executable(metabench
  cli/main.cpp
  cli/client.cpp
  cli/output.cpp
  cli/cmd_daemon.cpp
  cli/cmd_sim_spring.cpp
  cli/cmd_sim_fold.cpp
  cli/cmd_sim_mechanism.cpp
  cli/cmd_track.cpp
  cli/cmd_device.cpp
  cli/cmd_motion.cpp
  cli/cmd_import.cpp
  cli/cmd_calibrate.cpp
  cli/calibration_list.cpp
  cli/text_table.cpp
  cli/cmd_lab.cpp
  cli/cmd_specimen_edit.cpp
  cli/cmd_dashboard.cpp
  cli/cmd_instrument.cpp
)
target_link_libraries(metabench PRIVATE metabench_daemon metabench_run_report CLI11::CLI11 PkgConfig::HTTPLIB)

add_executable(metabenchd metabenchd.cpp)
include(GNUInstallDirs)
# The simulated bench is found in the source tree, or where `cmake --install` put it.
target_compile_definitions(metabenchd PRIVATE METABENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  METABENCH_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/metabench")
target_link_libraries(metabenchd PRIVATE metabench_api CLI11::CLI11)
