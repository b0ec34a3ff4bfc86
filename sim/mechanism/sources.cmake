# Mechanism simulator: grid model, constraint graph, enumeration, Ipopt motion (reduced and direct formulations).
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
)
target_link_libraries(metabench_sim PUBLIC nlohmann_json::nlohmann_json)
