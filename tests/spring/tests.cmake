# Tests of this area: metabench_test(...) calls.
metabench_test(test_spring_models LABEL unit SOURCES spring/test_spring_models.cpp LIBS metabench_analysis)
metabench_test(test_spring_features LABEL unit SOURCES spring/test_spring_features.cpp LIBS metabench_analysis)
metabench_test(test_virtual_spring LABEL unit SOURCES spring/test_virtual_spring.cpp LIBS metabench_analysis)
metabench_test(test_spring_report LABEL unit SOURCES spring/test_spring_report.cpp
  LIBS metabench_analysis opencv_core opencv_imgcodecs)
metabench_test(test_sim_spring_cli LABEL unit SOURCES spring/test_sim_spring_cli.cpp LIBS nlohmann_json::nlohmann_json)
target_compile_definitions(test_sim_spring_cli PRIVATE METABENCH_CLI="$<TARGET_FILE:metabench>")
add_dependencies(test_sim_spring_cli metabench)
metabench_test(test_spring_on_world LABEL unit SOURCES spring/test_spring_on_world.cpp LIBS metabench_analysis)
