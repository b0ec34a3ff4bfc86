# Cycle metrics: per-cycle summaries of cycling runs, accumulated sample by sample.
target_sources(metabench_analysis PRIVATE
  cycles/cycle_summary.cpp
)
