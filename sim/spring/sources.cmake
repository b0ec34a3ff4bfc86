# Bistable spring models.
target_sources(metabench_sim PRIVATE
  spring/spring_model.cpp
  spring/curved_beam.cpp
  spring/bit_cell.cpp
  spring/virtual_spring.cpp
  spring/spring_cell.cpp
)
