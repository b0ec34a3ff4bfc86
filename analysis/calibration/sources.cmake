# Calibration fits: bounded robust least squares and the residuals of each cell type's predictor.
target_sources(metabench_analysis PRIVATE
  calibration/calibration_problem.cpp
  calibration/fit.cpp
  calibration/fold_fit.cpp
  calibration/mechanism_fit.cpp
  calibration/spring_fit.cpp
)
