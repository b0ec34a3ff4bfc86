# Plots and reports (SVG, PNG): force-displacement, parameter-grid pictures.
target_sources(metabench_analysis PRIVATE
)
