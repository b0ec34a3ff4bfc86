# The rigid stop (load-frame calibration) as a cell type.
target_sources(metabench_sim PRIVATE
  stop/rigid_stop.cpp
)
