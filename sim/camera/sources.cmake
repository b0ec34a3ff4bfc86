# Simulated camera: renders fiducial markers with known ground truth.
target_sources(metabench_sim PRIVATE
)
