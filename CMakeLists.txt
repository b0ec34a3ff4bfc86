# metabench: hardware-in-the-loop test-bench controller for 3D-printed metamaterial cells.
cmake_minimum_required(VERSION 3.25)
project(metabench VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(METABENCH_WITH_SERIAL "Build the libserialport transport" ON)
option(METABENCH_WITH_MODBUS "Build the libmodbus transport" ON)
option(METABENCH_WITH_HID "Build the hidapi transport" ON)
option(METABENCH_BUILD_TESTS "Build the test suite" ON)
option(METABENCH_BUILD_BENCH "Build the benchmarks" ON)

find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d aruco)
find_package(SQLite3 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(tomlplusplus REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
if(METABENCH_WITH_SERIAL)
  pkg_check_modules(SERIALPORT REQUIRED IMPORTED_TARGET libserialport)
endif()
if(METABENCH_WITH_MODBUS)
  pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
endif()
if(METABENCH_WITH_HID)
  pkg_check_modules(HIDAPI REQUIRED IMPORTED_TARGET hidapi-hidraw)
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# Dependencies run one way: config <- sim <- drivers, analysis <- daemon. Nothing depends on daemon.
add_subdirectory(config)
add_subdirectory(sim)
add_subdirectory(analysis)
add_subdirectory(drivers)
add_subdirectory(daemon)
include(config/install.cmake)

if(METABENCH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# `cmake --build build --target demo`: a spring characterization on the simulated bench.
add_custom_target(demo
  COMMAND ${CMAKE_COMMAND} -E env METABENCH_BIN=$<TARGET_FILE_DIR:metabench>
          bash ${CMAKE_SOURCE_DIR}/daemon/demo.sh ${CMAKE_BINARY_DIR}/demo
  DEPENDS metabench metabenchd
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
  USES_TERMINAL)
