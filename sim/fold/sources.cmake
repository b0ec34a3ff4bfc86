# Fold-cell row model.
target_sources(metabench_sim PRIVATE
  fold/fold_model.cpp
)
