# Simulated camera: renders fiducial markers with known ground truth, their patterns from OpenCV's ArUco
# dictionaries (marker_patterns).
target_sources(metabench_sim PRIVATE
  camera/marker_renderer.cpp
  camera/marker_sequence.cpp
  camera/marker_patterns.cpp
)
target_link_libraries(metabench_sim PUBLIC opencv_core opencv_imgproc opencv_aruco)
