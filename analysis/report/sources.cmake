# Plots and reports (SVG, PNG): force-displacement, parameter-grid, durability, fold-row and mechanism-motion pictures.
target_sources(metabench_analysis PRIVATE
  report/calibration_report.cpp
  report/canvas.cpp
  report/plot.cpp
  report/durability_report.cpp
  report/fold_report.cpp
  report/fold_batch.cpp
  report/motion_report.cpp
  report/spring_report.cpp
  report/sweep_report.cpp
)
target_link_libraries(metabench_analysis PRIVATE opencv_core opencv_imgproc opencv_imgcodecs)
