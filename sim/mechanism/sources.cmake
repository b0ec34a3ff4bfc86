# Mechanism simulator: grid model, constraint graph, enumeration, Ipopt motion (reduced and direct formulations),
# the slot drive of the bench, the virtual printed mechanism, its hinge wear and the mechanism cell type.
target_sources(metabench_sim PRIVATE
  ipopt_lock.cpp
  mechanism/mechanism.cpp
  mechanism/constraint_graph.cpp
  mechanism/enumeration.cpp
  mechanism/nlp.cpp
  mechanism/reduced.cpp
  mechanism/direct.cpp
  mechanism/motion.cpp
  mechanism/size_bound.cpp
  mechanism/align.cpp
  mechanism/slot.cpp
  mechanism/slot_calibration.cpp
  mechanism/virtual_mechanism.cpp
  mechanism/mechanism_wear.cpp
  mechanism/mechanism_cell.cpp
)
target_link_libraries(metabench_sim PUBLIC nlohmann_json::nlohmann_json)
