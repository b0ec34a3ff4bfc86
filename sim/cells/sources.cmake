# Cell-type registry.
target_sources(metabench_sim PRIVATE
  cells/registry.cpp
)
