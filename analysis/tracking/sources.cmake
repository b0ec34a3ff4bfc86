# Marker tracking: ArUco detection, sub-pixel refinement, frame-to-frame tracking, calibration.
target_sources(metabench_analysis PRIVATE
  tracking/aruco_backend.cpp
  tracking/edge_refine.cpp
  tracking/tracker.cpp
  tracking/calibration.cpp
  tracking/track_output.cpp
)
target_link_libraries(metabench_analysis PUBLIC opencv_core opencv_imgproc opencv_calib3d opencv_aruco)
