# Fold-row curves: online detection of fold events (snaps) in the force of a compressed row.
target_sources(metabench_analysis PRIVATE
  fold/fold_detector.cpp
)
