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

# libFuzzer targets for the protocol parsers and the Modbus register decoding (clang only, METABENCH_FUZZ;
# see tests/fuzz/README.md). Each links its parser source compiled with coverage, nothing else.
if(METABENCH_FUZZ)
  metabench_fuzz(mark10 drivers/fuzz/fuzz_mark10.cpp ${PROJECT_SOURCE_DIR}/drivers/mark10/mark10_protocol.cpp)
  metabench_fuzz(imada drivers/fuzz/fuzz_imada.cpp ${PROJECT_SOURCE_DIR}/drivers/imada/imada_protocol.cpp)
  metabench_fuzz(zaber drivers/fuzz/fuzz_zaber.cpp ${PROJECT_SOURCE_DIR}/drivers/zaber/zaber_protocol.cpp)
  metabench_fuzz(grbl drivers/fuzz/fuzz_grbl.cpp ${PROJECT_SOURCE_DIR}/drivers/grbl/grbl_protocol.cpp)
  metabench_fuzz(phidget drivers/fuzz/fuzz_phidget.cpp
    ${PROJECT_SOURCE_DIR}/drivers/phidget_bridge/phidget_protocol.cpp)
  metabench_fuzz(modbus drivers/fuzz/fuzz_modbus.cpp
    ${PROJECT_SOURCE_DIR}/drivers/modbus_indicator/indicator_protocol.cpp
    ${PROJECT_SOURCE_DIR}/drivers/oriental_az/az_protocol.cpp)
endif()

# The bring-up CLI as a child process against the emulators.
metabench_test(test_driver_cli LABEL driver SOURCES drivers/test_cli.cpp
  LIBS metabench_driver_emulators nlohmann_json::nlohmann_json)
target_compile_definitions(test_driver_cli PRIVATE METABENCH_CLI="$<TARGET_FILE:metabench>")
add_dependencies(test_driver_cli metabench)
