# Tests of this area: metabench_test(...) calls.
metabench_test(test_mechanism_file LABEL unit SOURCES mechanism/test_mechanism_file.cpp LIBS metabench_sim)
metabench_test(test_mechanism_graph LABEL unit SOURCES mechanism/test_constraint_graph.cpp LIBS metabench_sim)
metabench_test(test_mechanism_enumeration LABEL unit SOURCES mechanism/test_enumeration.cpp LIBS metabench_sim)
metabench_test(test_mechanism_motion LABEL unit SOURCES mechanism/test_motion.cpp LIBS metabench_sim)
metabench_test(test_mechanism_cli LABEL unit SOURCES mechanism/test_cli.cpp LIBS nlohmann_json::nlohmann_json)
target_compile_definitions(test_mechanism_cli PRIVATE METABENCH_CLI="$<TARGET_FILE:metabench>")
add_dependencies(test_mechanism_cli metabench)
