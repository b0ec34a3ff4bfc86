# Mechanism simulator: grid model, constraint graph, Ipopt motion (issue: mechanism simulator).
target_sources(metabench_sim PRIVATE
)
