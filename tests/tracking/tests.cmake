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
