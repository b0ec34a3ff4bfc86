# Bistable spring models.
target_sources(metabench_sim PRIVATE
)
