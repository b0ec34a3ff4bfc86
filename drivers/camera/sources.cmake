# Camera drivers (OpenCV VideoCapture) and the simulated camera device.
target_sources(metabench_drivers PRIVATE
  camera/video_camera.cpp
  camera/sim_camera.cpp
)
# The sim camera takes its marker patterns from sim/camera (metabench_sim), not from analysis.
target_link_libraries(metabench_drivers PUBLIC opencv_videoio opencv_imgproc)
