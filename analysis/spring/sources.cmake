# Spring curve features: charge/trigger forces, stroke, energies, bistability.
target_sources(metabench_analysis PRIVATE
  spring/spring_features.cpp
)
