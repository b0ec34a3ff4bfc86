# Marker tracking: ArUco detection, sub-pixel refinement, frame-to-frame tracking, calibration.
target_sources(metabench_analysis PRIVATE
)
