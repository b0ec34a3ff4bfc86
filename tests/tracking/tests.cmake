# Tests of this area: metabench_test(...) calls.
metabench_test(test_marker_renderer LABEL unit SOURCES tracking/test_marker_renderer.cpp
  LIBS metabench_sim metabench_analysis)
metabench_test(test_edge_refine LABEL unit SOURCES tracking/test_edge_refine.cpp
  LIBS metabench_sim metabench_analysis)
metabench_test(test_tracker LABEL unit SOURCES tracking/test_tracker.cpp
  LIBS metabench_sim metabench_analysis)
metabench_test(test_calibration LABEL unit SOURCES tracking/test_calibration.cpp
  LIBS metabench_sim metabench_analysis)
metabench_test(test_cameras LABEL conformance SOURCES tracking/test_cameras.cpp
  LIBS metabench_drivers metabench_analysis metabench_sim opencv_imgcodecs opencv_videoio)
metabench_test(test_track_cli LABEL conformance SOURCES tracking/test_track_cli.cpp
  LIBS metabench_drivers metabench_sim metabench_analysis opencv_videoio opencv_imgcodecs
  nlohmann_json::nlohmann_json)
target_compile_definitions(test_track_cli PRIVATE METABENCH_CLI="$<TARGET_FILE:metabench>")
add_dependencies(test_track_cli metabench)
