# Test suite in tiers (ctest labels): unit, driver, conformance, system. Benchmarks live in bench/.
find_package(GTest REQUIRED)
include(GoogleTest)

# metabench_test(NAME LABEL <unit|driver|conformance|system> SOURCES ... [LIBS ...])
function(metabench_test name)
  cmake_parse_arguments(T "" "LABEL" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gmock GTest::gtest_main)
  gtest_discover_tests(${name} PROPERTIES LABELS ${T_LABEL} DISCOVERY_TIMEOUT 60
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endfunction()

include(unit/tests.cmake)
include(spring/tests.cmake)
include(mechanism/tests.cmake)
include(tracking/tests.cmake)
include(drivers/tests.cmake)
include(system/tests.cmake)

if(METABENCH_BUILD_BENCH)
  add_subdirectory(bench)
endif()
