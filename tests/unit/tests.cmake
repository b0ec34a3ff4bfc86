metabench_test(test_config LABEL unit SOURCES unit/test_config.cpp LIBS metabench_config)
metabench_test(test_world LABEL unit SOURCES unit/test_world.cpp LIBS metabench_drivers)
