# Fold-cell row model and the virtual printed row of the simulated bench.
target_sources(metabench_sim PRIVATE
  fold/fold_model.cpp
  fold/virtual_fold_row.cpp
)
