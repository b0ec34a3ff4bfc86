# Test suite in tiers (ctest labels): unit, driver, conformance, system. Benchmarks live in bench/.
find_package(GTest REQUIRED)
include(GoogleTest)

# metabench_test(NAME LABEL <unit|driver|conformance|system|faults> SOURCES ... [LIBS ...])
function(metabench_test name)
  cmake_parse_arguments(T "" "LABEL" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gmock GTest::gtest_main)
  # System tests start daemons whose samplers run in real time, guarded by a 250 ms watchdog: they run alone,
  # so that the other tests of a parallel ctest cannot starve a 2-core machine's sampler past it.
  set(serial "")
  if(T_LABEL STREQUAL "system" OR T_LABEL STREQUAL "faults")
    set(serial RUN_SERIAL TRUE)
  endif()
  # Every test case ends within 300 s or fails (a hang must not stall the suite).
  gtest_discover_tests(${name} PROPERTIES LABELS ${T_LABEL} TIMEOUT 300 ${serial} DISCOVERY_TIMEOUT 60
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endfunction()

# libFuzzer targets (clang only): metabench_fuzz(NAME SOURCES...) builds fuzz_NAME from its sources compiled
# with coverage and ASan/UBSan, and adds it to the `fuzzers` target. Corpora and how to run: tests/fuzz/README.md.
option(METABENCH_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
if(METABENCH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "METABENCH_FUZZ needs clang (libFuzzer): CC=clang CXX=clang++ cmake ...")
  endif()
  add_custom_target(fuzzers)
endif()
function(metabench_fuzz name)
  add_executable(fuzz_${name} ${ARGN})
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  add_dependencies(fuzzers fuzz_${name})
endfunction()

include(unit/tests.cmake)
include(spring/tests.cmake)
include(mechanism/tests.cmake)
include(tracking/tests.cmake)
include(drivers/tests.cmake)
include(fuzz/tests.cmake)
include(system/tests.cmake)
include(layering/tests.cmake)
include(install/tests.cmake)

if(METABENCH_BUILD_BENCH)
  add_subdirectory(bench)
endif()
