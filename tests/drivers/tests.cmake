# Driver tests: protocol modules byte for byte, every driver against an emulator of its wire protocol
# (ptys and loopback TCP only), fault injection, and the conformance suites over every implementation.
add_library(metabench_driver_emulators STATIC
  drivers/emulators/pty_emulator.cpp
  drivers/emulators/mark10_emulator.cpp
  drivers/emulators/imada_emulator.cpp
  drivers/emulators/zaber_emulator.cpp
  drivers/emulators/grbl_emulator.cpp
  drivers/emulators/modbus_emulator.cpp
  drivers/emulators/az_emulator.cpp
  drivers/emulators/indicator_emulator.cpp
  drivers/emulators/fake_phidget.cpp
)
target_include_directories(metabench_driver_emulators PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(metabench_driver_emulators PUBLIC metabench_drivers Threads::Threads)

metabench_test(test_driver_protocols LABEL driver SOURCES drivers/test_protocols.cpp LIBS metabench_drivers)
metabench_test(test_driver_transport LABEL driver SOURCES drivers/test_transport.cpp LIBS metabench_driver_emulators)
if(METABENCH_WITH_SERIAL)
  # Interposes libc symbols for libserialport: keep it in its own executable.
  metabench_test(test_driver_libserialport LABEL driver SOURCES drivers/test_libserialport.cpp
    LIBS metabench_driver_emulators ${CMAKE_DL_LIBS})
endif()
metabench_test(test_driver_configs LABEL driver SOURCES drivers/test_configs.cpp LIBS metabench_drivers)
metabench_test(test_driver_gauges LABEL driver SOURCES drivers/test_gauges.cpp LIBS metabench_driver_emulators)
metabench_test(test_driver_stages LABEL driver SOURCES drivers/test_stages.cpp LIBS metabench_driver_emulators)
metabench_test(test_driver_conformance LABEL conformance SOURCES drivers/test_conformance.cpp
  LIBS metabench_driver_emulators)

# Manual hardware harnesses: built, never run by ctest.
add_executable(hil_gauge hil/hil_gauge.cpp)
target_link_libraries(hil_gauge PRIVATE metabench_drivers)
add_executable(hil_stage hil/hil_stage.cpp)
target_link_libraries(hil_stage PRIVATE metabench_drivers)

# libFuzzer targets for the protocol parsers (clang only). Each links its parser source compiled with
# coverage, nothing else. Build and run:
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DMETABENCH_FUZZ=ON && cmake --build build-fuzz --target fuzz_mark10
#   build-fuzz/tests/fuzz_mark10 -max_total_time=60 tests/drivers/fuzz/corpus/mark10
option(METABENCH_FUZZ "Build libFuzzer targets for the driver protocol parsers (needs clang)" OFF)
if(METABENCH_FUZZ)
  set(fuzz_sources_mark10 ${PROJECT_SOURCE_DIR}/drivers/mark10/mark10_protocol.cpp)
  set(fuzz_sources_imada ${PROJECT_SOURCE_DIR}/drivers/imada/imada_protocol.cpp)
  set(fuzz_sources_zaber ${PROJECT_SOURCE_DIR}/drivers/zaber/zaber_protocol.cpp)
  set(fuzz_sources_grbl ${PROJECT_SOURCE_DIR}/drivers/grbl/grbl_protocol.cpp)
  set(fuzz_sources_phidget ${PROJECT_SOURCE_DIR}/drivers/phidget_bridge/phidget_protocol.cpp)
  foreach(target mark10 imada zaber grbl phidget)
    add_executable(fuzz_${target} drivers/fuzz/fuzz_${target}.cpp ${fuzz_sources_${target}})
    target_include_directories(fuzz_${target} PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  endforeach()
endif()

# The bring-up CLI as a child process against the emulators.
metabench_test(test_driver_cli LABEL driver SOURCES drivers/test_cli.cpp
  LIBS metabench_driver_emulators nlohmann_json::nlohmann_json)
target_compile_definitions(test_driver_cli PRIVATE METABENCH_CLI="$<TARGET_FILE:metabench>")
add_dependencies(test_driver_cli metabench)
