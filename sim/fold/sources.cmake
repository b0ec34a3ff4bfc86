# Fold-cell row model, the virtual printed row of the simulated bench, and the fold-row cell type.
target_sources(metabench_sim PRIVATE
  fold/fold_model.cpp
  fold/virtual_fold_row.cpp
  fold/fold_cell.cpp
)
