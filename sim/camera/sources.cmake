# Simulated camera: renders fiducial markers with known ground truth.
target_sources(metabench_sim PRIVATE
  camera/marker_renderer.cpp
  camera/marker_sequence.cpp
)
target_link_libraries(metabench_sim PUBLIC opencv_core opencv_imgproc)
